"""Bring your own controller: MATLAB .mat + TOML and python-control imports, and their checks."""

from __future__ import annotations

import re
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.io

from conftest import CPU_KEYS, shortened
from controllers.lti import from_statespace, save_lti
from controllers.lti.executor import LTIController
from controllers.lti.matlab import load_mat
from controllers.lti.spec import LTISpec, load_lti
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.cli import main
from testbed.errors import ControllerError
from testbed.runner import simulate

MU_TOML = 'name = "mu"\ncommand_level = "velocity"\ninputs = ["tracking_error"]\n' \
          'feedforward = "reference_velocity"\n'


@pytest.fixture(scope="module")
def mu() -> LTISpec:
    return load_lti(SYNTHESIZED_DIR / "mu.npz")


@pytest.fixture(scope="module")
def reference_run(mu):
    return simulate(shortened("paper", 0.4), LTIController(mu), seed=3)


def _same_run(a, b) -> None:
    """Bit-identical trajectories and metrics (wall-clock keys aside)."""
    for key in ("q", "qdot", "u", "tau", "h"):
        assert np.array_equal(getattr(a.log, key), getattr(b.log, key)), key
    strip = lambda m: {k: v for k, v in m.items() if k not in CPU_KEYS}  # noqa: E731
    assert strip(a.metrics) == strip(b.metrics)


def _write_mat(folder: Path, variables: dict, toml: str | None = MU_TOML,
               name: str = "K") -> Path:
    path = folder / f"{name}.mat"
    scipy.io.savemat(path, variables)
    if toml is not None:
        path.with_suffix(".toml").write_text(toml)
    return path


def _mu_vars(spec: LTISpec, **changes) -> dict:
    out = {"A": spec.A, "B": spec.B, "C": spec.C, "D": spec.D, "Ts": spec.dt}
    out.update(changes)
    return {k: v for k, v in out.items() if v is not None}


def test_mat_round_trip_is_the_same_controller(tmp_path, mu, reference_run) -> None:
    path = _write_mat(tmp_path, _mu_vars(mu))
    spec = load_mat(path)
    for key in "ABCD":
        assert np.array_equal(getattr(spec, key), getattr(mu, key))
    assert (spec.dt, spec.inputs, spec.feedforward) == (mu.dt, mu.inputs, mu.feedforward)
    controller = make_controller(str(path))  # the --controller K.mat path
    _same_run(simulate(shortened("paper", 0.4), controller, seed=3), reference_run)


def test_regime_is_recorded_and_saved(tmp_path, mu) -> None:
    path = _write_mat(tmp_path, _mu_vars(mu), MU_TOML + 'regime = "paper_soft"\n')
    spec = load_mat(path)
    assert spec.metadata["regime"] == "paper_soft"
    assert load_lti(save_lti(spec, tmp_path / "again")[0]).metadata["regime"] == "paper_soft"
    plain = tmp_path / "plain.toml"  # an explicit sidecar path, without a regime
    plain.write_text(MU_TOML)
    assert "regime" not in load_mat(path, sidecar=plain).metadata


def test_mat_struct_and_flags_instead_of_a_sidecar(tmp_path, mu) -> None:
    path = _write_mat(tmp_path, {"S": _mu_vars(mu)}, toml=None)
    spec = load_mat(path, command_level="velocity", inputs=["tracking_error"],
                    feedforward="reference_velocity")
    assert spec.name == "K" and np.array_equal(spec.B, mu.B)


def test_statespace_round_trip_through_our_format(tmp_path, mu, reference_run) -> None:
    sys = control.ss(mu.A, mu.B, mu.C, mu.D, mu.dt, name="mu")
    spec = from_statespace(sys, command_level="velocity", inputs=["tracking_error"],
                           feedforward="reference_velocity")
    npz, side = save_lti(spec, tmp_path / "mine")
    back = load_lti(npz)
    for key in "ABCD":
        assert np.array_equal(getattr(back, key), getattr(mu, key))
    assert back.name == "mu" and side.is_file()
    _same_run(simulate(shortened("paper", 0.4), make_controller(str(npz)), seed=3),
              reference_run)


def test_continuous_statespace_is_sampled_by_tustin(mu) -> None:
    """The inverse bilinear map of mu, sampled again with Tustin, is mu (to rounding)."""
    n, t = mu.order, mu.dt
    inv = np.linalg.inv(mu.A + np.eye(n))
    a_c = 2 / t * (mu.A - np.eye(n)) @ inv
    b_c = 2 / np.sqrt(t) * inv @ mu.B
    c_c = 2 / np.sqrt(t) * mu.C @ inv
    d_c = mu.D - mu.C @ inv @ mu.B
    spec = from_statespace(control.ss(a_c, b_c, c_c, d_c), command_level="velocity",
                           inputs=["tracking_error"], feedforward="reference_velocity")
    assert spec.metadata["synthesis"]["discretization"] == "bilinear at 0.001 s"
    # scipy's bilinear map scales the state differently: compare the frequency responses
    def response(s: LTISpec, z: complex) -> np.ndarray:
        return s.C @ np.linalg.solve(z * np.eye(n) - s.A, s.B) + s.D

    for z in np.exp(1j * np.linspace(0.01, 3.0, 7)):
        assert np.allclose(response(spec, z), response(mu, z), rtol=1e-7, atol=1e-9)
    with pytest.raises(ControllerError, match="continuous-time .* a discrete controller is "
                                              "required"):
        from_statespace(control.ss(a_c, b_c, c_c, d_c), command_level="velocity",
                        inputs=["tracking_error"], require_discrete=True)


@pytest.mark.parametrize("sys,match", [
    (control.ss(0.5, np.ones((1, 3)), np.ones((3, 1)), np.zeros((3, 3)), 0.01),
     r"sample time dt = 0.01 s, the testbed's control period is 0.001 s"),
    (control.ss(0.5, np.ones((1, 3)), np.ones((3, 1)), np.zeros((3, 3)), True),
     "discrete-time with no sampling period"),
    (control.ss(1.5, np.ones((1, 3)), np.ones((3, 1)), np.zeros((3, 3)), 0.001),
     "unstable, spectral radius of A is 1.5"),
    (control.ss(0.5, np.ones((1, 2)), np.ones((3, 1)), np.zeros((3, 2)), 0.001),
     r"B must have shape \(1, 3\)"),
    ("not a system", "expected a control.StateSpace"),
])
def test_bad_statespaces(sys, match) -> None:
    with pytest.raises(ControllerError, match=match):
        from_statespace(sys, command_level="velocity", inputs=["tracking_error"])


def _bad(mu: LTISpec):
    """(variables or None, TOML or None, expected message) of each bad file."""
    nan_a = mu.A.copy()
    nan_a[0, 0] = np.nan
    return [
        ({"A": mu.A, "B": mu.B, "C": mu.C}, MU_TOML, r"expected variables A, B, C, D"),
        ({"S": {"A": mu.A, "B": mu.B, "C": mu.C}}, MU_TOML, r"missing variables \['D'\]"),
        (_mu_vars(mu, B=mu.B[:, :2]), MU_TOML, r"B must have shape \(33, 3\)"),
        (_mu_vars(mu, A=nan_a), MU_TOML, "A contains NaN or inf"),
        (_mu_vars(mu, A=1.01 * np.eye(33)), MU_TOML, "controller is unstable"),
        (_mu_vars(mu, Ts=None), MU_TOML + "require_discrete = true\n",
         r"continuous-time \(Ts = None\) but a discrete controller is required"),
        (_mu_vars(mu, Ts=0.002), MU_TOML, r"sample time Ts = 0.002 s, the testbed's control"),
        (_mu_vars(mu, Ts=-1.0), MU_TOML, "unspecified sample time"),
        (_mu_vars(mu), MU_TOML + "dt = 0.002\n", "disagrees with dt = 0.002"),
        (_mu_vars(mu), None, r"no sidecar .*K\.toml and no flags for \['command_level', "
                             r"'inputs'\]"),
        (_mu_vars(mu), MU_TOML + "input_units = ['deg', 'deg', 'deg']\n",
         r"input_units \['deg', 'deg', 'deg'\] do not match .* \['rad', 'rad', 'rad'\]"),
        (_mu_vars(mu), MU_TOML + "colour = 'red'\n", r"unknown sidecar keys \['colour'\]"),
        (_mu_vars(mu), MU_TOML + "discretize = 'magic'\n", None),  # discrete: not used
        (_mu_vars(mu, Ts=0.0), MU_TOML + "discretize = 'magic'\n",
         "unknown discretization method 'magic'"),
        (_mu_vars(mu), "inputs = [", "not valid TOML"),
        (None, MU_TOML, "not a readable MATLAB .mat file"),
    ]


@pytest.mark.parametrize("case", range(16))
def test_bad_mat_files_name_the_file(tmp_path, mu, case) -> None:
    variables, toml, match = _bad(mu)[case]
    if variables is None:
        path = tmp_path / "K.mat"
        path.write_bytes(b"MATLAB 5.0 MAT-file, but then nothing")
        path.with_suffix(".toml").write_text(toml or "")
    else:
        path = _write_mat(tmp_path, variables, toml)
    if match is None:
        assert load_mat(path).order == 33
        return
    with pytest.raises(ControllerError, match=match) as info:
        load_mat(path)
    message = str(info.value)
    assert "\n" not in message and str(path.parent) in message, message


def test_missing_mat_file_and_cli_one_line_error(tmp_path, capsys) -> None:
    with pytest.raises(ControllerError, match=re.escape(f"'{tmp_path / 'no.mat'}' does not")):
        load_mat(tmp_path / "no.mat")
    path = _write_mat(tmp_path, {"A": np.eye(1) * 2, "B": np.ones((1, 3)),
                                 "C": np.ones((3, 1)), "D": np.eye(3), "Ts": 0.001})
    assert main(["run", "--scenario", "paper", "--controller", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and str(path) in err
    assert "unstable" in err


def test_static_gain_mat_is_the_velocity_pd(tmp_path) -> None:
    """MATLAB's empty A, B, C of a static gain: u = qdot_d + kp (q_d - q), the PD baseline."""
    from controllers.baselines import VelocityPD

    pd = VelocityPD()
    path = _write_mat(tmp_path, {"A": np.zeros((0, 0)), "B": np.zeros((0, 0)),
                                 "C": np.zeros((0, 0)), "D": pd.kp * np.eye(3), "Ts": 1e-3},
                      MU_TOML.replace('"mu"', '"pd_mat"'))
    spec = load_mat(path)
    assert spec.order == 0 and spec.B.shape == (0, 3) and spec.C.shape == (3, 0)
    scenario = shortened("paper", 0.3)
    ours, theirs = simulate(scenario, make_controller(str(path)), 1), simulate(scenario, pd, 1)
    np.testing.assert_allclose(ours.log.q, theirs.log.q, rtol=0, atol=1e-12)


def test_a_saved_matlab_object_is_refused_with_the_fix(tmp_path, monkeypatch) -> None:
    """``save K.mat K`` of an ss object: scipy sees an opaque MATLAB object, not matrices."""
    opaque = scipy.io.matlab.MatlabOpaque(np.zeros(1, dtype=[("s0", "O"), ("arr", "O")]))
    path = _write_mat(tmp_path, {"x": 1.0})
    monkeypatch.setattr(scipy.io, "loadmat", lambda *a, **k: {"K": opaque})
    with pytest.raises(ControllerError, match=r"\['K'\] are MATLAB objects.*ssdata\(K\)"):
        load_mat(path)
