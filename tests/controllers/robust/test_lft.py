import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.lft import (
    UncertainSystem,
    UReal,
    lft_lower,
    lft_upper,
    pull_delta,
)

OMEGA = np.logspace(-2, 2, 25)


def _same(a: control.StateSpace, b: control.StateSpace) -> None:
    np.testing.assert_allclose(freqresp_batch(a, OMEGA), freqresp_batch(b, OMEGA), rtol=1e-9,
                               atol=1e-12)


def test_constant_lfts_match_formulas() -> None:
    rng = np.random.default_rng(0)
    p = rng.standard_normal((5, 4))
    delta = rng.standard_normal((2, 3))  # 3 outputs feed it, it drives 2 inputs
    p11, p12, p21, p22 = p[:3, :2], p[:3, 2:], p[3:, :2], p[3:, 2:]
    expected = p22 + p21 @ delta @ np.linalg.solve(np.eye(3) - p11 @ delta, p12)
    np.testing.assert_allclose(lft_upper(p, delta), expected, rtol=1e-12)
    k = rng.standard_normal((1, 2))  # 2 measurements, 1 control
    q11, q12, q21, q22 = p[:3, :3], p[:3, 3:], p[3:, :3], p[3:, 3:]
    expected_l = q11 + q12 @ k @ np.linalg.solve(np.eye(2) - q22 @ k, q21)
    np.testing.assert_allclose(lft_lower(p, k), expected_l, rtol=1e-12)


def test_lft_lower_is_negative_feedback_for_the_standard_plant() -> None:
    g = control.ss(control.tf([2.0, 1.0], [1.0, 3.0, 2.0]))
    k = control.ss(control.tf([5.0], [1.0, 4.0]))
    # z = G (w + u), v = -G (w + u), u = K v  =>  z = G (I + K G)^-1 w = feedback(G, K)
    p = control.ss(g.A, np.hstack([g.B, g.B]), np.vstack([g.C, -g.C]),
                   np.block([[g.D, g.D], [-g.D, -g.D]]))
    _same(lft_lower(p, k), control.feedback(g, k))  # type: ignore[arg-type]


def test_lft_upper_closes_first_channels() -> None:
    # F_u(P, Delta) with Delta dynamic equals F_l of the interconnection with channels flipped
    g = control.rss(3, 2, 2)
    delta = control.ss(control.tf([1.0], [1.0, 1.0]))
    p = control.ss(g.A, g.B, g.C, g.D)
    flipped = control.ss(g.A, g.B[:, ::-1], g.C[::-1, :], g.D[::-1, ::-1])
    _same(lft_upper(p, delta), lft_lower(flipped, delta))  # type: ignore[arg-type]
    # entry (2, 2) of the closed loop against the scalar formula
    resp = freqresp_batch(p, OMEGA)
    dr = freqresp_batch(delta, OMEGA)[:, 0, 0]
    formula = resp[:, 1, 1] + resp[:, 1, 0] * dr * resp[:, 0, 1] / (1 - resp[:, 0, 0] * dr)
    got = freqresp_batch(lft_upper(p, delta), OMEGA)[:, 0, 0]  # type: ignore[arg-type]
    np.testing.assert_allclose(got, formula, rtol=1e-9)


def test_ill_posed_loop_is_refused() -> None:
    p = np.array([[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(RobustControlError, match="ill-posed"):
        lft_upper(p, np.array([[1.0]]))
    with pytest.raises(RobustControlError, match="only"):
        lft_upper(p, np.ones((3, 3)))


@pytest.mark.parametrize("delta", [-1.0, -0.3, 0.0, 0.7, 1.0])
def test_ureal_lft_reproduces_parameter(delta: float) -> None:
    k = UReal("k", 2.0, range=(1.0, 4.0))
    assert lft_upper(k.lft, [[delta]])[0, 0] == pytest.approx(k.value(delta))
    assert k.value(-1) == 1.0 and k.value(1) == 4.0
    assert k.value(k.normalize(2.0)) == pytest.approx(2.0)
    c = UReal("c", -5.0, percent=20)
    assert lft_upper(c.lft, [[delta]])[0, 0] == pytest.approx(-5.0 + delta)  # |nominal| 20 %


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({}, "exactly one"), ({"range": (2.0, 1.0)}, "lo < hi"), ({"range": (3.0, 4.0)}, "outside"),
     ({"percent": -1.0}, "percent")],
)
def test_ureal_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(RobustControlError, match=match):
        UReal("p", 2.0, **kwargs)


def test_pull_delta_and_sample_reproduce_the_uncertain_plant() -> None:
    # G(s) = k / (s + a) with k = 2 +- 50 %: x' = -a x + k u, y = x. Pull k out:
    # k u = 2 u + 1 * delta * (u)  ->  Delta input = u (output "yk"), Delta output into x'.
    k = UReal("k", 2.0, percent=50)
    a = 3.0
    sys = control.ss([[-a]], [[k.scale, k.center]], [[0.0], [1.0]], [[0.0, 1.0], [0.0, 0.0]],
                     inputs=["uk", "u"], outputs=["yk", "y"])
    unc = pull_delta(sys, [("k", [-1, 0], ["yk"], ["uk"])])
    assert isinstance(unc, UncertainSystem) and unc.blk.as_blk.tolist() == [[-1, 0]]
    for d in (-1.0, 0.0, 0.4, 1.0):
        expected = control.ss([[-a]], [[k.value(d)]], [[1.0]], [[0.0]])
        _same(unc.sample({"k": d}), expected)
    _same(unc.nominal(), control.ss([[-a]], [[2.0]], [[1.0]], [[0.0]]))
    with pytest.raises(RobustControlError, match="unknown blocks"):
        unc.sample({"q": 0.1})
    with pytest.raises(RobustControlError, match="real"):
        unc.sample({"k": 0.1j})
    with pytest.raises(RobustControlError, match="not usable"):
        pull_delta(sys, [("k", [-1, 0], ["nope"], ["uk"])])
