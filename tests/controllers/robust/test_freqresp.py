import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.statespace.freqresp import check_omega, default_grid, freqresp_batch


def _reference(sys: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    resp = sys.frequency_response(omega, squeeze=False)
    return np.moveaxis(np.asarray(resp.complex), -1, 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_python_control_continuous(seed: int) -> None:
    sys = control.rss(6, 3, 2, strictly_proper=False)
    rng = np.random.default_rng(seed)
    sys = control.ss(sys.A, sys.B + 0.1 * rng.standard_normal(sys.B.shape), sys.C, sys.D)
    omega = np.logspace(-2, 2, 50)
    got = freqresp_batch(sys, omega)
    assert got.shape == (50, 3, 2)
    np.testing.assert_allclose(got, _reference(sys, omega), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got[7], sys(1j * omega[7]), rtol=1e-9, atol=1e-12)


def test_matches_python_control_discrete() -> None:
    sys = control.drss(5, 2, 3)
    sys.dt = 0.01
    omega = np.logspace(-1, np.log10(np.pi / 0.01), 40)
    np.testing.assert_allclose(freqresp_batch(sys, omega), _reference(sys, omega), rtol=1e-9,
                               atol=1e-12)


def test_defective_matrix_uses_hessenberg_path() -> None:
    # A Jordan block: eigenvectors are (numerically) parallel, the modal path is unusable.
    a = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    sys = control.ss(a, np.ones((3, 1)), np.eye(3), np.zeros((3, 1)))
    omega = np.array([0.1, 1.0, 10.0])
    expected = np.stack([np.linalg.solve(1j * w * np.eye(3) - a, np.ones((3, 1))) for w in omega])
    np.testing.assert_allclose(freqresp_batch(sys, omega), expected, rtol=1e-12)


def test_static_gain() -> None:
    sys = control.ss([], [], [], [[2.0, 3.0]])
    np.testing.assert_allclose(freqresp_batch(sys, [1.0, 2.0]), [[[2.0, 3.0]]] * 2)


@pytest.mark.parametrize(
    ("omega", "match"),
    [([0.0, 1.0], "> 0"), ([1.0, np.inf], "finite"), ([], "non-empty"), ([[1.0]], "1-D")],
)
def test_bad_grids(omega: object, match: str) -> None:
    with pytest.raises(RobustControlError, match=match):
        check_omega(omega)  # type: ignore[arg-type]


def test_discrete_grid_above_nyquist_refused() -> None:
    sys = control.drss(2, 1, 1)
    sys.dt = 0.1
    with pytest.raises(RobustControlError, match="pi/dt"):
        freqresp_batch(sys, [40.0])


def test_default_grid_covers_poles() -> None:
    sys = control.ss(control.tf([1], [1, 101, 100]))  # poles at 1 and 100 rad/s
    w = default_grid(sys, 100)
    assert w.size == 100 and w[0] == pytest.approx(1e-2) and w[-1] == pytest.approx(1e4)
    assert np.all(np.diff(w) > 0)
    dsys = control.c2d(sys, 0.01)
    assert default_grid(dsys, 50)[-1] < np.pi / 0.01
