import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.ucover import ucover

OMEGA = np.logspace(-3, 3, 120)


def _resp(sys: control.StateSpace) -> np.ndarray:
    return freqresp_batch(control.ss(sys), OMEGA)


def _stable_min_phase(w: control.StateSpace) -> bool:
    tf = control.tf(w)
    return bool(np.all(np.real(tf.poles()) < 0) and np.all(np.real(tf.zeros()) < 0))


def test_recovers_a_known_first_order_weight() -> None:
    g0 = control.tf([1.0], [1.0, 1.0])
    w_true = control.tf([1.0, 0.2], [0.5, 1.0])  # S&P's w_I
    phases = np.exp(1j * np.linspace(0, 2 * np.pi, 7, endpoint=False))
    g0r, wr = _resp(g0), _resp(w_true)
    fam = np.stack([g0r * (1 + p * wr) for p in phases])  # complex constant perturbations
    res = ucover(_resp(g0), fam, OMEGA, order=1)
    wt = np.abs(_resp(w_true)[:, 0, 0])
    np.testing.assert_allclose(res.rel_error, wt, rtol=1e-9)
    assert np.all(res.weight_mag >= res.rel_error)
    np.testing.assert_allclose(res.weight_mag, wt, rtol=2e-3)  # the fit is (nearly) exact
    np.testing.assert_allclose(np.abs(_resp(res.weight)[:, 0, 0]), res.weight_mag, rtol=1e-9)
    assert _stable_min_phase(res.weight)


@pytest.mark.parametrize("side", ["output", "input"])
def test_parametric_family_is_covered_mimo(side: str) -> None:
    base = np.array([[1.0, 0.4], [0.2, 1.5]])
    def plant(k: float, tau: float) -> np.ndarray:
        g = control.tf([1.0], [tau, 1.0])
        return _resp(control.ss(g))[:, 0, 0][:, None, None] * (k * base)
    g0 = plant(1.0, 1.0)
    fam = np.stack([plant(k, t) for k in (0.8, 1.0, 1.25) for t in (0.7, 1.0, 1.4)])
    res = ucover(g0, fam, OMEGA, order=2, side=side)  # type: ignore[arg-type]
    e = fam - g0[None]
    inv = np.linalg.inv(g0)
    rel = e @ inv[None] if side == "output" else inv[None] @ e
    bound = np.max(np.linalg.norm(rel, 2, axis=(-2, -1)), axis=0)
    np.testing.assert_allclose(res.rel_error, bound, rtol=1e-12)
    assert np.all(np.abs(_resp(res.weight)[:, 0, 0]) >= bound)
    assert _stable_min_phase(res.weight)
    assert res.weight.nstates == 2


def test_constant_cover() -> None:
    g0 = np.ones(OMEGA.size, dtype=complex)
    res = ucover(g0, np.stack([g0 * 1.3, g0 * 0.9]), OMEGA, order=0)
    assert res.weight.nstates == 0
    np.testing.assert_allclose(res.weight_mag, 0.3 * (1 + 1e-9), rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"order": -1}, "order"), ({"side": "left"}, "side"),
     ({"family_resp": np.ones((2, 5))}, "expected nominal")],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    g0 = np.ones(OMEGA.size, dtype=complex)
    args = {"nominal_resp": g0, "family_resp": np.stack([g0 * 1.1]), "omega": OMEGA}
    args.update(kwargs)
    with pytest.raises(RobustControlError, match=match):
        ucover(**args)
