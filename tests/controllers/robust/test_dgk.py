"""Mixed-mu synthesis (D-G-K) on a plant with two real parameters, checked by gridding.

``G(s) = k / (s + a)`` with ``k, a = 1 +- 50 %`` (``examples.real_parameter_plant``). The complex
D-K controller (real parameters covered by complex blocks) is the start; D-G-K must lower the
mixed mu, and at the peak frequency a grid over the real parameters must land between the
bounds: for real ``delta`` on a grid, ``mu >= 1/t`` as soon as
``t sigma_max(F_u(M, t diag(delta))) >= 1`` (the full performance block closes the loop).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from controllers.robust.examples import REAL_PARAMETER_BLK, real_parameter_plant
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import is_stable
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.structure.lft import lft_upper
from controllers.robust.synthesis.dgk import certified_mixed_mu, dgk
from controllers.robust.synthesis.musyn import MusynResult, musyn

COMPLEX_BLK = [[1, 0], [1, 0], [1, 2]]


@pytest.fixture(scope="module")
def designs() -> tuple[MusynResult, MusynResult]:
    p = real_parameter_plant()
    dk_res = musyn(p, 1, 1, COMPLEX_BLK, verbose=False)
    return dk_res, dgk(p, 1, 1, REAL_PARAMETER_BLK, omega=dk_res.omega, fit_order=1,
                       start=dk_res)


def _gridded_mu(m: np.ndarray, n: int = 41) -> float:
    """Largest 1/t with t sigma(F_u(M, t diag(delta))) >= 1 for some delta on the grid."""
    grid = np.linspace(-1.0, 1.0, n)
    deltas = np.array([np.diag([x, y]) for x in grid for y in grid])  # (n^2, 2, 2)

    def hit(t: float) -> bool:
        inner = np.eye(2) - m[:2, :2] @ (t * deltas)
        if np.any(np.linalg.cond(inner) > 1e12):
            return True  # the real loop alone is singular
        fu = m[2:, 2:] + m[2:, :2] @ (t * deltas) @ np.linalg.solve(inner, m[:2, 2:])
        return bool(np.any(t * np.linalg.norm(fu, 2, axis=(-2, -1)) >= 1.0))

    lo, hi = 1e-3, 1e3  # t: hit(hi) holds, hit(lo) does not
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if hit(mid) else (mid, hi)
    return 1.0 / hi


def test_dgk_beats_the_complex_dk_controller(designs) -> None:
    dk_res, dgk_res = designs
    p = real_parameter_plant()
    structure = BlockStructure.from_blk(REAL_PARAMETER_BLK)
    mixed_dk, _ = certified_mixed_mu(p.lft(dk_res.K, nu=1, ny=1), structure, dgk_res.omega)
    assert dgk_res.mu_peak <= mixed_dk * 0.97  # real parameters scaled as real pay off
    assert dgk_res.mu_peak <= dgk_res.gamma * (1 + 1e-6)  # the K step's beta bounds mu
    assert dgk_res.gamma <= dgk_res.mu_peak * 1.02  # and the fitted D, G make it tight
    assert dgk_res.history[0].mu_upper == pytest.approx(mixed_dk, rel=1e-3)  # starts from D-K
    cl = p.lft(dgk_res.K, nu=1, ny=1)
    for da in (-1.0, 1.0):  # mu < 1: stable at every parameter corner
        for dkk in (-1.0, 1.0):
            assert is_stable(lft_upper(cl, np.diag([da, dkk])))


@pytest.mark.parametrize("which", [0, 1])
def test_gridded_worst_case_agrees_with_the_bounds(designs, which: int) -> None:
    res = designs[which]
    p = real_parameter_plant()
    cl = p.lft(res.K, nu=1, ny=1)
    w = np.asarray(res.omega)
    b = mussv(freqresp_batch(cl, w), REAL_PARAMETER_BLK, w)
    k = int(np.argmax(b.upper))
    m = freqresp_batch(cl, w[k : k + 1])[0]
    grid = _gridded_mu(m)
    assert grid <= b.upper[k] * (1 + 1e-6)  # a grid point is one structured Delta
    assert grid >= b.lower[k] * 0.98  # and the grid reaches the certified lower bound


def test_dgk_with_more_measurements_than_controls() -> None:
    """nmeas = 2, ncon = 1: the plant measures y twice (the second copy with a little noise).

    The D and G fits close the loop with K's outputs as controls; with the sides swapped (the
    bug this pins) the fit step built a wrong loop whenever nmeas != ncon. The extra
    measurement adds no information, so the result matches the square problem's.
    """
    p = real_parameter_plant()
    n_x = p.nstates
    b, c, d = np.asarray(p.B), np.asarray(p.C), np.asarray(p.D)
    # inputs [w_delta (2), w (1), n2 (1), u (1)]; outputs [z_delta (2), z (2), y, y + 1e-3 n2]
    b_aug = np.hstack([b[:, :3], np.zeros((n_x, 1)), b[:, 3:]])
    d_aug = np.hstack([d[:, :3], np.zeros((d.shape[0], 1)), d[:, 3:]])
    y2 = np.hstack([d_aug[-1:, :3], [[1e-3]], d_aug[-1:, 4:]])
    p_aug = control.ss(p.A, b_aug, np.vstack([c, c[-1:]]), np.vstack([d_aug, y2]))
    blk = [[-1, 0], [-1, 0], [2, 2]]
    square = dgk(p, 1, 1, REAL_PARAMETER_BLK, max_iter=2, fit_order=1)
    wide = dgk(p_aug, 2, 1, blk, omega=square.omega, max_iter=2, fit_order=1)
    assert wide.K.ninputs == 2 and wide.K.noutputs == 1
    assert is_stable(p_aug.lft(wide.K, nu=1, ny=2))
    assert wide.mu_peak == pytest.approx(square.mu_peak, rel=0.05)


def test_dgk_started_from_a_controller_never_ends_above_it(designs) -> None:
    """start = K: K is the first iterate, so the best iterate's mixed mu is at most K's."""
    dk_res, _ = designs
    p = real_parameter_plant()
    res = dgk(p, 1, 1, REAL_PARAMETER_BLK, omega=dk_res.omega, fit_order=1, start=dk_res.K,
              max_iter=2)
    structure = BlockStructure.from_blk(REAL_PARAMETER_BLK)
    k_mu, _ = certified_mixed_mu(p.lft(dk_res.K, nu=1, ny=1), structure,
                                 np.asarray(dk_res.omega))
    assert res.mu_peak <= k_mu + 1e-9
    assert is_stable(p.lft(res.K, nu=1, ny=1))
