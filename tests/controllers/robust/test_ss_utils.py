"""State-space hygiene: minimal realizations, fast-mode residualization, H-inf norm, balred."""

from __future__ import annotations

import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.statespace.hygiene import (
    balance_minimize,
    balred,
    hinf_norm,
    is_stable,
    validate_ss,
)


def _grid_norm(sys: control.StateSpace, w: np.ndarray) -> float:
    if sys.isdtime():
        fr = sys(np.exp(1j * w * sys.dt))
    else:
        fr = sys(1j * w)
    return float(np.max(np.linalg.svd(np.moveaxis(fr, 2, 0), compute_uv=False)[:, 0]))


def _stable_random(seed: int, n: int = 6, p: int = 2, m: int = 3) -> control.StateSpace:
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(n)
    return control.ss(a, rng.standard_normal((n, m)), rng.standard_normal((p, n)),
                      rng.standard_normal((p, m)))


def test_minimal_realization_removes_hidden_modes_and_keeps_response() -> None:
    g = _stable_random(0)
    # a mode uncontrollable from every input and an unobservable one
    a = np.block([[g.A, np.zeros((6, 2))], [np.zeros((2, 6)), np.diag([-3.0, -7.0])]])
    b = np.vstack([g.B, np.zeros((1, 3)), np.ones((1, 3))])
    c = np.hstack([g.C, np.ones((2, 1)), np.zeros((2, 1))])
    big = control.ss(a, b, c, g.D)
    small = balance_minimize(big)
    assert small.nstates == 6
    s = np.array([0.1j, 1j, 10j, 1.0])
    np.testing.assert_allclose(small(s), big(s), rtol=1e-9, atol=1e-10)


def test_fast_mode_residualized_with_dc_gain_kept() -> None:
    g = _stable_random(1)
    fast = control.ss(-1e9, 1e4, 1e4, 0.0)  # DC gain 0.1, pole at 1e9 rad/s
    big = control.append(g, fast)
    kept = balance_minimize(big)
    cut = balance_minimize(big, fast_cutoff=1e6)
    assert kept.nstates == 7 and cut.nstates == 6
    np.testing.assert_allclose(cut(0.0), big(0.0), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(cut(1j), big(1j), rtol=1e-6, atol=1e-9)
    only_fast = balance_minimize(fast, fast_cutoff=1e6)
    assert only_fast.nstates == 0
    assert only_fast.D[0, 0] == pytest.approx(0.1)


@pytest.mark.parametrize("discrete", [False, True])
def test_hinf_norm_matches_dense_grid(discrete: bool) -> None:
    g = _stable_random(2)
    if discrete:
        g = control.c2d(g, 0.05)
        w = np.linspace(1e-4, np.pi / 0.05, 20001)
    else:
        w = np.logspace(-3, 3, 20001)
    norm, fpeak = hinf_norm(g)
    grid = _grid_norm(g, w)
    assert grid <= norm * (1 + 1e-9)
    assert norm == pytest.approx(grid, rel=1e-4)
    assert _grid_norm(g, np.array([fpeak])) == pytest.approx(norm, rel=1e-6)


def test_hinf_norm_unstable_is_inf_and_static_is_sigma_max() -> None:
    assert hinf_norm(control.ss(1.0, 1.0, 1.0, 0.0))[0] == np.inf
    d = np.array([[3.0, 0.0], [0.0, -4.0]])
    assert hinf_norm(control.ss([], [], [], d))[0] == pytest.approx(4.0)


def test_is_stable_continuous_and_discrete() -> None:
    assert is_stable(control.ss(-1.0, 1.0, 1.0, 0.0))
    assert not is_stable(control.ss(0.0, 1.0, 1.0, 0.0))
    assert is_stable(control.ss(0.9, 1.0, 1.0, 0.0, 0.1))
    assert not is_stable(control.ss(-1.0, 1.0, 1.0, 0.0, 0.1))


def test_balred_error_within_twice_tail_of_hankel_singular_values() -> None:
    g = _stable_random(3, n=8)
    hsv = np.sort(np.abs(control.hsvd(g)))[::-1]
    r = balred(g, 4)
    assert r.nstates == 4
    err = hinf_norm(control.ss(g) - r)[0]
    assert err <= 2.0 * hsv[4:].sum() * (1 + 1e-6)


def test_balred_keeps_unstable_part() -> None:
    g = control.append(_stable_random(4, n=5, p=1, m=1), control.ss(0.5, 1.0, 1.0, 0.0))
    r = balred(g, 3)
    eig = r.poles()
    assert np.sum(eig.real > 0) == 1
    assert np.any(np.isclose(eig, 0.5))


@pytest.mark.parametrize(
    ("sys", "match"),
    [
        ("not a system", "expected a control.StateSpace"),
        (control.ss(np.array([[np.nan]]), [[1.0]], [[1.0]], [[0.0]]), "NaN or inf"),
    ],
)
def test_validate_ss_rejects(sys: object, match: str) -> None:
    with pytest.raises(RobustControlError, match=match):
        validate_ss(sys)


def test_balred_rejects_bad_order() -> None:
    with pytest.raises(RobustControlError, match="order must be an int"):
        balred(_stable_random(5), 9)
