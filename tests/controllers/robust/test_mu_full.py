"""Full D/G scalings of ``mussv`` and the real-block lower bound, against known values.

* repeated scalars ``delta I``: mu is the spectral radius (complex) or the largest real
  eigenvalue magnitude (real), which the full scalings reach and the split bound does not;
* rank-one ``M = a b^H`` with real and complex scalars: Young's exact formula
  ``mu = inf_x sum_real |Re z_i + x Im z_i| + sum_complex |z_i| sqrt(1 + x^2)``,
  ``z_i = conj(b_i) a_i`` (Young 1994; the D-G bound is exact for rank one);
* random mixed structures: lower <= full <= split;
* the all-real lower bound returns a real, structured Delta with ``det(I - M Delta) = 0``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from controllers.robust.errors import RobustControlError
from controllers.robust.mu.full import certified_bound
from controllers.robust.mu.mussv import mussv
from controllers.robust.structure.block_structure import BlockStructure


def _crandn(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _with_eigenvalues(rng: np.random.Generator, lam: np.ndarray) -> np.ndarray:
    v = _crandn(rng, lam.size, lam.size)
    return v @ np.diag(lam) @ np.linalg.inv(v)


def test_repeated_real_scalar_is_the_largest_real_eigenvalue() -> None:
    m = _with_eigenvalues(np.random.default_rng(1), np.array([0.7, -1.3, 2.0j]))
    res = mussv(m, [[-3, 0]])
    assert res.lower == pytest.approx(1.3, rel=1e-9)  # delta = -1/1.3
    assert res.upper == pytest.approx(1.3, rel=2e-3)
    assert res.upper >= 1.3 * (1 - 1e-9)
    assert res.split_upper > 1.4  # independent scalars see the complex eigenvalue's share


def test_repeated_complex_scalar_is_the_spectral_radius() -> None:
    m = _with_eigenvalues(np.random.default_rng(2), np.array([0.7, -1.3j, 0.2 + 0.1j]))
    res = mussv(m, [[3, 0]])
    assert res.upper == pytest.approx(1.3, rel=2e-3)
    assert res.lower == pytest.approx(1.3, rel=1e-6)
    assert res.split_upper > res.upper * 1.2
    # the reported bound is what the returned scalings certify
    assert certified_bound(m, res.d_full, res.g_full) == pytest.approx(res.upper, rel=1e-9)


def _young_rank_one(z: np.ndarray, real: np.ndarray) -> float:
    def f(x: float) -> float:
        return float(np.sum(np.abs(z[real].real + x * z[real].imag))
                     + np.sum(np.abs(z[~real])) * np.sqrt(1 + x * x))
    sol = scipy.optimize.minimize_scalar(f, bounds=(-1e3, 1e3), method="bounded",
                                         options={"xatol": 1e-12})
    return min(float(sol.fun), f(0.0))


@pytest.mark.parametrize("seed", range(3))
def test_rank_one_mixed_matches_youngs_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    blk = [[-1, 0], [-1, 0], [1, 0], [-1, 0]]
    a, b = _crandn(rng, 4), _crandn(rng, 4)
    m = np.outer(a, b.conj())
    exact = _young_rank_one(b.conj() * a, np.array([True, True, False, True]))
    full = mussv(m, blk, scalings="full")
    split = mussv(m, blk, scalings="split")
    assert full.upper == pytest.approx(exact, rel=2e-3)
    assert full.upper >= exact * (1 - 1e-6)  # certified: never below mu
    assert exact * (1 - 1e-6) <= split.upper <= exact * 1.01  # same bound, AB13MD cruder
    assert full.lower <= exact * (1 + 1e-9)


@pytest.mark.parametrize("blk", [[[-2, 0], [1, 0], [2, 2]], [[2, 0], [-1, 0], [1, 0]],
                                 [[-2, 0], [3, 0]]])
def test_full_bound_between_lower_and_split(blk: list[list[int]]) -> None:
    rng = np.random.default_rng(7)
    n = BlockStructure.from_blk(blk).m_shape[0]
    stack = np.stack([_crandn(rng, n, n) for _ in range(3)])
    res = mussv(stack, blk)  # "auto": repeated blocks, so full scalings
    assert res.split_upper is not None
    assert np.all(res.upper <= np.asarray(res.split_upper) * (1 + 1e-9))
    assert np.all(res.upper >= np.asarray(res.lower) * (1 - 1e-9))
    assert np.any(res.upper < np.asarray(res.split_upper) * (1 - 1e-3))  # it does tighten


@pytest.mark.parametrize("seed", range(4))
def test_real_lower_bound_certificate(seed: int) -> None:
    """Complex M, real scalars: the edge search finds a real Delta the power iteration misses."""
    rng = np.random.default_rng(seed + 3)
    m = _crandn(rng, 4, 4)
    structure = BlockStructure.from_blk([[-1, 0]] * 4)
    res = mussv(m, structure)
    delta = np.asarray(res.delta)
    assert res.lower > 0 and res.lower <= res.upper * (1 + 1e-9)
    assert structure.structure_error(delta) <= 1e-12  # diagonal and real
    assert np.linalg.norm(delta, 2) == pytest.approx(1.0 / res.lower, rel=1e-9)
    smin = np.linalg.svd(np.eye(4) - m @ delta, compute_uv=False)[-1]
    assert smin <= 1e-9 * max(1.0, np.linalg.norm(m, 2) * np.linalg.norm(delta, 2))


def test_split_is_default_without_repeated_blocks_and_bad_option() -> None:
    m = _crandn(np.random.default_rng(0), 3, 3)
    res = mussv(m, [[-1, 0], [1, 0], [1, 0]])
    assert res.split_upper is None and res.d_full is None
    with pytest.raises(RobustControlError, match="scalings"):
        mussv(m, [[-1, 0], [1, 0], [1, 0]], scalings="diag")


@pytest.mark.parametrize("seed", range(3))
def test_mixed_lower_bound_vertex_search(seed: int) -> None:
    """Two real scalars and a complex one: the vertex search beats the power iteration."""
    from controllers.robust.mu.lower import lower_bound

    rng = np.random.default_rng(seed)
    blk = [[-1, 0], [-1, 0], [1, 0]]
    structure = BlockStructure.from_blk(blk)
    m = _crandn(rng, 3, 3)
    res = mussv(m, blk)
    power, _ = lower_bound(m[None], structure, restarts=2, max_iter=30, seed=0)
    assert res.lower >= float(power[0]) * (1 - 1e-12)
    assert res.lower <= res.upper * (1 + 1e-9)
    delta = np.asarray(res.delta)
    assert structure.structure_error(delta) <= 1e-12
    assert np.linalg.norm(delta, 2) == pytest.approx(1.0 / res.lower, rel=1e-9)
    smin = np.linalg.svd(np.eye(3) - m @ delta, compute_uv=False)[-1]
    assert smin <= 1e-9 * max(1.0, np.linalg.norm(m, 2) * np.linalg.norm(delta, 2))
    if seed == 0:
        assert res.lower > 1.5 * float(power[0])  # 1.64 against the power iteration's 0.77
