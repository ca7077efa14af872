import itertools

import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.mu.mussv import MuBounds, mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.block_structure import BlockStructure


def _crandn(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _check_certificate(m: np.ndarray, res: MuBounds, structure: BlockStructure) -> None:
    """The achieving Delta makes I - M Delta singular, is structured, has norm 1/lower."""
    delta = np.asarray(res.delta)
    assert structure.structure_error(delta) <= 1e-12
    if float(res.lower) == 0.0:  # type: ignore[arg-type]
        assert np.all(delta == 0)
        return
    p = m.shape[0]
    smin = np.linalg.svd(np.eye(p) - m @ delta, compute_uv=False)[-1]
    assert smin <= 1e-9 * max(1.0, np.linalg.norm(m, 2) * np.linalg.norm(delta, 2))
    assert np.linalg.norm(delta, 2) == pytest.approx(1.0 / res.lower, rel=1e-9)


# ------------------------------------------------------------------------ block structures
def test_blk_parsing_and_dimensions() -> None:
    s = BlockStructure.from_blk([[-1, 0], [2, 0], [2, 3], [1, 1], [-3, 0]])
    assert [b.kind for b in s.blocks] == ["real", "complex", "full", "complex", "real"]
    assert s.delta_shape == (1 + 2 + 2 + 1 + 3, 1 + 2 + 3 + 1 + 3)
    assert s.m_shape == (10, 9)  # M is (sum c) x (sum r)
    nblock, itype, owner = s.ab13md_structure()
    assert nblock.tolist() == [1, 1, 1, 3, 1, 1, 1, 1]
    assert itype.tolist() == [1, 2, 2, 2, 2, 1, 1, 1]
    assert owner.tolist() == [0, 1, 1, 2, 3, 4, 4, 4]
    assert s.n_padded == 10


@pytest.mark.parametrize(
    ("blk", "match"),
    [
        ([], "non-empty"),
        ([[0, 0]], "nonzero"),
        ([[-2, 3]], "full block"),
        ([[1.5, 0]], "two integers"),
        ([[1, 2, 3]], "two integers"),
        ([["a", 0]], "two integers"),
    ],
)
def test_bad_blk(blk: object, match: str) -> None:
    with pytest.raises(RobustControlError, match=match):
        BlockStructure.from_blk(blk)  # type: ignore[arg-type]


def test_wrong_m_shape_is_refused_before_slycot() -> None:
    with pytest.raises(RobustControlError, match="sum of c_i by sum of r_i"):
        mussv(np.ones((3, 2)), [[3, 2]])  # [3, 2] needs M 2x3
    with pytest.raises(RobustControlError, match="NaN"):
        mussv(np.full((2, 2), np.nan), [[1, 0], [1, 0]])
    with pytest.raises(RobustControlError, match="omega has 3"):
        mussv(np.ones((2, 1, 1)), [[1, 0]], omega=[1.0, 2.0, 3.0])


# ------------------------------------------------------------------------- known values
@pytest.mark.parametrize("shape", [(4, 4), (3, 5), (5, 2)])
def test_full_block_is_sigma_max(shape: tuple[int, int]) -> None:
    m = _crandn(np.random.default_rng(0), *shape)
    blk = [[shape[1], shape[0]]]
    res = mussv(m, blk)
    sigma = np.linalg.norm(m, 2)
    assert res.upper == pytest.approx(sigma, rel=1e-12)
    assert res.lower == pytest.approx(sigma, rel=1e-9)
    _check_certificate(m, res, BlockStructure.from_blk(blk))


@pytest.mark.parametrize("seed", range(4))
def test_rank_one_complex_scalars_closed_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = _crandn(rng, 5), _crandn(rng, 5)
    m = np.outer(a, b.conj())
    res = mussv(m, [[1, 0]] * 5)
    exact = np.sum(np.abs(a * b))
    assert res.upper == pytest.approx(exact, rel=1e-5)
    assert res.lower == pytest.approx(exact, rel=1e-9)
    _check_certificate(m, res, BlockStructure.from_blk([[1, 0]] * 5))


def test_rank_one_repeated_scalar_split_is_conservative_only_upstairs() -> None:
    # M = a b^H with a repeated complex scalar of multiplicity 2 and a full 2x2 block:
    # mu = |b_1^H a_1| + ||a_2|| ||b_2|| exactly; splitting the repeated scalar gives the
    # upper bound |a_11 b_11| + |a_12 b_12| + ... >= mu, the lower bound stays exact. The
    # full scalings (the default with a repeated block) reach mu.
    rng = np.random.default_rng(7)
    a, b = _crandn(rng, 4), _crandn(rng, 4)
    m = np.outer(a, b.conj())
    blk = [[2, 0], [2, 2]]
    res = mussv(m, blk, scalings="split")
    exact = abs(np.vdot(b[:2], a[:2])) + np.linalg.norm(a[2:]) * np.linalg.norm(b[2:])
    split = np.sum(np.abs(a[:2] * b[:2])) + np.linalg.norm(a[2:]) * np.linalg.norm(b[2:])
    assert res.lower == pytest.approx(exact, rel=1e-8)
    assert res.upper == pytest.approx(split, rel=1e-5)
    assert res.upper >= exact * (1 - 1e-9)
    _check_certificate(m, res, BlockStructure.from_blk(blk))
    full = mussv(m, blk)
    assert full.upper == pytest.approx(exact, rel=1e-3)
    assert full.upper >= exact * (1 - 1e-9)
    assert full.split_upper == pytest.approx(split, rel=1e-5)


def _real_mu_brute_force(m: np.ndarray) -> float:
    """Real scalars: det(I - t M Q) is multi-affine in Q, so mu is the largest real
    eigenvalue magnitude of M Q over the vertices Q = diag(+-1)."""
    best = 0.0
    for signs in itertools.product([-1.0, 1.0], repeat=m.shape[0]):
        lam = np.linalg.eigvals(m @ np.diag(signs))
        real = lam[np.abs(lam.imag) <= 1e-9 * np.abs(lam)]
        if real.size:
            best = max(best, float(np.max(np.abs(real.real))))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_real_scalars_against_vertex_enumeration(seed: int) -> None:
    m = np.random.default_rng(seed).standard_normal((4, 4))
    blk = [[-1, 0]] * 4
    res = mussv(m, blk)
    truth = _real_mu_brute_force(m)
    assert res.lower <= truth * (1 + 1e-9)
    assert truth <= res.upper * (1 + 1e-6)
    assert res.lower >= 0.9 * truth  # the power iteration finds (nearly) the worst vertex
    _check_certificate(m, res, BlockStructure.from_blk(blk))
    assert np.all(np.isreal(res.delta))


def test_single_real_scalar() -> None:
    assert mussv(np.array([[-3.0]]), [[-1, 0]]).lower == pytest.approx(3.0)
    assert mussv(np.array([[-3.0]]), [[-1, 0]]).upper == pytest.approx(3.0)
    res = mussv(np.array([[1.0 + 2.0j]]), [[-1, 0]])  # mu = 0: delta would need to be complex
    assert res.lower == 0.0 and res.upper >= 0.0


# ---------------------------------------------------------------------- random structures
@pytest.mark.parametrize(
    "blk",
    [
        [[-1, 0], [1, 0], [2, 2], [-1, 0], [1, 0]],
        [[-2, 0], [3, 0], [2, 3], [1, 0]],
        [[1, 0], [1, 0], [2, 2]],
        [[-1, 0], [2, 1], [-1, 0]],
    ],
)
def test_random_structured_bounds_and_certificates(blk: list[list[int]]) -> None:
    structure = BlockStructure.from_blk(blk)
    rng = np.random.default_rng(11)
    stack = _crandn(rng, 6, *structure.m_shape)
    res = mussv(stack, blk)
    upper, lower = np.asarray(res.upper), np.asarray(res.lower)
    assert np.all(lower <= upper * (1 + 1e-6))
    assert np.all(lower > 0.5 * upper)  # mixed problems with complex blocks: a decent bound
    for k in range(6):
        one = MuBounds(upper[k], lower[k], None, res.delta[k], res.d[k], res.g[k], upper[k],
                       None, lower[k], res.scaling_owner, structure)
        _check_certificate(stack[k], one, structure)


def test_d_scaling_certifies_complex_upper_bound() -> None:
    blk = [[1, 0], [2, 2], [1, 0]]
    m = _crandn(np.random.default_rng(3), 4, 4)
    res = mussv(m, blk)
    d = np.asarray(res.d)
    assert d.shape == (3,) and d[-1] == 1.0 and np.all(d > 0)
    dd = np.repeat(d, [1, 2, 1])
    scaled = np.linalg.norm(np.diag(dd) @ m @ np.diag(1 / dd), 2)
    assert scaled == pytest.approx(res.upper, rel=1e-4)
    assert np.all(res.g == 0)


# ------------------------------------------------------------------- systems and sweeps
def test_statespace_input_matches_stack_and_reports_peak() -> None:
    sys = control.rss(4, 3, 3)
    omega = np.logspace(-1, 1, 30)
    blk = [[1, 0], [-1, 0], [1, 0]]
    res = mussv(sys, blk, omega)
    ref = mussv(freqresp_batch(sys, omega), blk, omega)
    np.testing.assert_allclose(res.upper, ref.upper)
    np.testing.assert_allclose(res.lower, ref.lower)
    k = int(np.argmax(res.upper))
    assert res.peak == res.upper[k] and res.peak_omega == omega[k]
    assert np.asarray(res.d).shape == (30, 3)
    assert not res.upper.flags.writeable  # type: ignore[union-attr]


def test_warm_start_matches_cold_and_seed_is_deterministic() -> None:
    structure = BlockStructure.from_blk([[-1, 0], [1, 0], [2, 2], [1, 0]])
    rng = np.random.default_rng(5)
    m0, m1 = _crandn(rng, 5, 5), _crandn(rng, 5, 5)
    stack = np.stack([m0 + t * m1 for t in np.linspace(0, 1, 25)])
    warm = mussv(stack, structure)
    cold = mussv(stack, structure, warm_start=False, lower=False)
    np.testing.assert_allclose(warm.upper, cold.upper, rtol=2e-3)
    again = mussv(stack, structure)
    np.testing.assert_array_equal(warm.lower, again.lower)
    assert np.all(np.asarray(cold.lower) == 0)


# -------------------------------------------------------- Skogestad & Postlethwaite benchmark
def _distillation_n(omega: np.ndarray) -> np.ndarray:
    """N(jw) of S&P's distillation column, inverse-based controller, input uncertainty.

    Inputs (u_Delta, w), outputs (y_Delta, z). The integrators of K = (0.7/s) G^-1 and of
    w_P = (s/2 + 0.05)/s are evaluated on the grid directly (omega > 0), no state space:
    L = G K = 0.7/s I, S = s/(s + 0.7) I, T_I = K G = 0.7/(s + 0.7) I.
    """
    g0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    s = 1j * omega[:, None, None]
    g = g0 / (75 * s + 1)
    ginv = np.linalg.inv(g0) * (75 * s + 1)
    w_i = (s + 0.2) / (0.5 * s + 1)
    w_p = (s / 2 + 0.05) / s
    sens = s / (s + 0.7)
    t_i = 0.7 / (s + 0.7)
    eye = np.eye(2)
    n11 = -w_i * t_i * eye
    n12 = -w_i * (0.7 / s) * ginv * sens  # -w_I K S
    n21 = w_p * sens * g
    n22 = w_p * sens * eye
    return np.block([[n11, n12], [n21, n22]])


def test_skogestad_distillation_inverse_based_controller() -> None:
    omega = np.logspace(-3, 2, 161)
    n = _distillation_n(omega)
    rp = mussv(n, [[1, 0], [1, 0], [2, 2]], omega)
    rs = mussv(n[:, :2, :2], [[1, 0], [1, 0]], omega)
    npf = mussv(n[:, 2:, 2:], [[2, 2]], omega)
    assert rp.peak == pytest.approx(5.78, abs=0.03)
    assert rp.peak_lower == pytest.approx(rp.peak, rel=0.01)
    assert rs.peak == pytest.approx(0.53, abs=0.01)
    assert npf.peak == pytest.approx(0.50, abs=0.01)
    assert 0.1 < rp.peak_omega < 10.0  # type: ignore[operator]
