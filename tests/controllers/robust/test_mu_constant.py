"""The constant-D scaled small-gain bound (``controllers.robust.mu.constant``) against closed forms.

(a) one matrix: constant D is the mu D bound; (b) N = [[0, a], [b, 0]]: mu = sqrt(|a b|) at each
frequency, the constant-D bound sqrt(sup |a| sup |b|) (peaks apart, so the two differ); (c) on
random systems mu <= the bound with free D on some blocks <= the bound with every D constant;
(d) a single full block: the H-inf norm.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.mu.constant import constant_d_bound, scaled_system
from controllers.robust.mu.convex_search import minimize_max
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import hinf_norm

#: Two lightly damped resonances, 1 and 10 rad/s: sup |a| = 1 / (2 z sqrt(1 - z^2)).
ZETA_A, W_A, ZETA_B, W_B = 0.1, 1.0, 0.2, 10.0


def _resonance(zeta: float, wn: float) -> control.StateSpace:
    return control.ss(control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2]))


def _peak(zeta: float) -> float:
    return 1.0 / (2 * zeta * np.sqrt(1 - zeta**2))


def _antidiagonal() -> control.StateSpace:
    """N = [[0, a], [b, 0]] as one 2x2 state space."""
    swap = control.ss([], [], [], [[0.0, 1.0], [1.0, 0.0]])  # a reads input 2, b input 1
    return control.append(_resonance(ZETA_A, W_A), _resonance(ZETA_B, W_B)) * swap


def _random_stable(rng: np.random.Generator, states: int, outs: int,
                   ins: int) -> control.StateSpace:
    a = -np.diag(np.logspace(-1, 2, states)) + 0.3 * rng.standard_normal((states, states))
    a -= (max(0.0, float(np.max(np.linalg.eigvals(a).real))) + 0.1) * np.eye(states)
    return control.ss(a, rng.standard_normal((states, ins)), rng.standard_normal((outs, states)),
                      rng.standard_normal((outs, ins)))


def _random_complex(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_static_matrix_bound_is_the_mu_upper_bound(seed: int) -> None:
    """(a) For one matrix every D is constant: the bound is AB13MD's D bound (complex blocks)."""
    blk = [[1, 0], [2, 2], [1, 0], [2, 1]]  # M is (1 + 2 + 1 + 1) x (1 + 2 + 1 + 2)
    m = _random_complex(np.random.default_rng(seed), (5, 6))
    res = constant_d_bound(m, blk)
    mu = mussv(m, blk)
    assert res.bound == pytest.approx(float(mu.upper), rel=1e-4)
    assert res.bound >= float(mu.lower) * (1 - 1e-9)
    assert res.peak_omega is None and not res.confirmed
    # the returned D certifies the number: sigma_max(D M D^-1) recomputed by hand
    d = res.d[0]
    out = np.repeat(d, [1, 2, 1, 1])
    inn = np.repeat(d, [1, 2, 1, 2])
    assert np.linalg.norm(out[:, None] * m / inn[None, :], 2) == pytest.approx(res.bound)


@pytest.fixture(scope="module")
def antidiagonal() -> tuple[control.StateSpace, np.ndarray]:
    return _antidiagonal(), np.logspace(-1, 2, 300)


def test_antidiagonal_mu_is_the_root_of_the_product(antidiagonal) -> None:
    """(b) mu(w) = sqrt(|a(jw) b(jw)|) for two scalar blocks, at every grid frequency."""
    n, w = antidiagonal
    resp = freqresp_batch(n, w)
    assert np.allclose(resp[:, 0, 0], 0) and np.allclose(resp[:, 1, 1], 0)
    mu = mussv(resp, [[1, 0], [1, 0]], w)
    closed = np.sqrt(np.abs(resp[:, 0, 1] * resp[:, 1, 0]))
    assert np.allclose(mu.upper, closed, rtol=1e-4)


def test_antidiagonal_constant_bound_is_the_root_of_the_peaks(antidiagonal) -> None:
    """(b) Constant D: sqrt(sup |a| sup |b|), confirmed by ab13dd, strictly above mu's peak."""
    n, w = antidiagonal
    res = constant_d_bound(n, [[1, 0], [1, 0]], w)
    closed = np.sqrt(_peak(ZETA_A) * _peak(ZETA_B))
    assert res.confirmed
    assert res.bound == pytest.approx(closed, rel=1e-4)
    # the optimal ratio balances the two peaks: d_1 / d_2 = sqrt(sup |b| / sup |a|)
    assert res.d[0, 0] == pytest.approx(np.sqrt(_peak(ZETA_B) / _peak(ZETA_A)), rel=1e-3)
    assert np.allclose(res.d, res.d[0])  # constant over frequency
    mu_peak = mussv(n, [[1, 0], [1, 0]], w, lower=False).peak
    assert res.lti_peak == pytest.approx(mu_peak, rel=1e-6)
    assert res.bound > 1.5 * mu_peak  # the two peaks are a decade apart


def test_one_constant_block_among_free_ones_is_the_mu_bound(antidiagonal) -> None:
    """With one block constant and the other free, a common factor removes the constraint."""
    n, w = antidiagonal
    res = constant_d_bound(n, [[1, 0], [1, 0]], w, constant=[0])
    assert not res.confirmed
    assert res.bound == pytest.approx(mussv(n, [[1, 0], [1, 0]], w, lower=False).peak, rel=1e-4)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_bound_orders_on_random_systems(seed: int) -> None:
    """(c) mu peak <= free D on the LTI blocks <= every D constant, on random stable systems."""
    blk = [[2, 1], [1, 0], [1, 2]]  # M is 4 x 4
    n = _random_stable(np.random.default_rng(seed), 6, 4, 4)
    assert np.all(np.linalg.eigvals(n.A).real < 0)
    w = np.logspace(-2, 2, 80)
    mu = mussv(n, blk, w, lower=False).peak
    mixed = constant_d_bound(n, blk, w, constant=[1, 2])
    every = constant_d_bound(n, blk, w)
    assert mu <= mixed.bound * (1 + 1e-4)
    assert mixed.bound <= every.bound * (1 + 1e-4)
    assert every.confirmed and every.bound >= every.grid_bound * (1 - 1e-9)
    # the constant scalings certify the number at every frequency, not only on the grid
    direct = hinf_norm(scaled_system(n, blk, every.d[0]))[0]
    assert direct == pytest.approx(every.bound, rel=1e-6)
    assert np.all(mixed.sigma <= mixed.bound * (1 + 1e-12))


def test_single_full_block_is_the_hinf_norm() -> None:
    """(d) One full block: D is a scalar, the bound is ||N||_inf."""
    n = _random_stable(np.random.default_rng(7), 4, 3, 2)
    res = constant_d_bound(n, [[2, 3]], np.logspace(-2, 3, 40))
    assert res.confirmed
    assert res.bound == pytest.approx(hinf_norm(n)[0], rel=1e-8)


def test_unstable_loop_certifies_nothing_and_bad_rows_are_refused() -> None:
    n = control.ss([[0.5]], [[1.0, 0.0]], [[1.0], [0.0]], [[0.0, 0.1], [0.2, 0.0]])
    assert constant_d_bound(n, [[1, 0], [1, 0]], np.logspace(-1, 1, 20)).bound == float("inf")
    with pytest.raises(RobustControlError):
        constant_d_bound(np.eye(2), [[1, 0], [1, 0]], constant=[2])


def test_cutting_planes_find_the_minimax_of_two_lines() -> None:
    """max(y, 2 - y) is smallest at y = 1 (a kink: no gradient method's smooth optimum)."""
    def lines(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([y[0], 2.0 - y[0]]), np.array([[1.0], [-1.0]])

    y, value = minimize_max(lines, np.array([-7.0]), 1e-9)
    assert y[0] == pytest.approx(1.0, abs=1e-8) and value == pytest.approx(1.0, abs=1e-8)
