"""Figures: every figure's data is the data of the run it came from, and its files exist.

The runs are `paper` cut to 2.5 s (the obstacle arc is 1.3-2.7 s, so the CBF filter and the
DSA-mu safety signal act), with the Sec. V disturbance moved to 1-2 s so that Fig. 10's window
lies inside the run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from conftest import shortened
from controllers.measurements import safety_signal
from controllers.registry import make_controller
from controllers.safety.cbf.filter import DEFAULT_DISTANCE_MARGIN, DEFAULT_GAMMA_CBF
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.errors import FigureError
from testbed.runner import simulate
from testbed.runner.metrics import tracking_error
from testbed.scenarios import Disturbance
from testbed.study.figures import (
    logged_activity,
    make_all_figures,
    plot_barrier,
    plot_monte_carlo,
    plot_mu_bounds,
    plot_paths,
    plot_safe_set,
    plot_torque_surfaces,
    plot_tracking_error,
)

NAMES = ("dsa_mu", "mu_cbf", "mu")


@pytest.fixture(scope="module")
def scenario():
    base = shortened("paper", 2.5)
    return dataclasses.replace(base, disturbance=Disturbance(enabled=True, start_s=1.0,
                                                             end_s=2.0))


@pytest.fixture(scope="module")
def runs_and_controllers(scenario):
    controllers = {n: make_controller(n) for n in NAMES}
    runs = {n: simulate(scenario, c, seed=1) for n, c in controllers.items()}
    return runs, controllers


@pytest.fixture(scope="module")
def runs(runs_and_controllers):
    return runs_and_controllers[0]


def _files_ok(fig) -> None:
    assert fig["png"].stat().st_size > 1000 and fig["svg"].stat().st_size > 1000
    assert fig["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in fig["svg"].read_bytes()[:2000]


def test_paths_are_the_logged_end_effector_positions(runs, tmp_path) -> None:
    fig = plot_paths(runs, tmp_path / "paths")
    _files_ok(fig)
    for name, run in runs.items():
        np.testing.assert_array_equal(fig["data"][name]["p_e_m"], run.log.p_e)
        np.testing.assert_array_equal(fig["data"][name]["p_e_m"],
                                      forward_kinematics(run.log.q))
        k = int(np.argmin(run.log.h))
        assert fig["data"][name]["t_min_h_s"] == run.log.t[k]
        np.testing.assert_allclose(fig["data"][name]["arm_m"][-1], run.log.p_e[k], atol=1e-12)
    np.testing.assert_array_equal(fig["data"]["reference_m"], runs["mu"].log.p_ref)


def test_barrier_minimum_is_the_metric(runs, tmp_path) -> None:
    fig = plot_barrier(runs, tmp_path / "h")
    _files_ok(fig)
    for name, run in runs.items():
        plotted = fig["data"][name]["h_m"]
        assert float(np.min(plotted)) == run.metrics["min_h_m"]
        assert fig["data"][name]["min_h_m"] == run.metrics["min_h_m"]
        np.testing.assert_array_equal(fig["data"][name]["t_s"], run.log.t)
    assert runs["mu"].metrics["min_h_m"] < 0 < runs["dsa_mu"].metrics["min_h_m"]


def test_tracking_error_gives_back_rmse_and_max_error(runs, tmp_path) -> None:
    fig = plot_tracking_error(runs, tmp_path / "err")
    _files_ok(fig)
    assert fig["data"]["window_s"] == (1.0, 2.0)
    for name, run in runs.items():
        err = fig["data"][name]["error_m"]
        np.testing.assert_array_equal(err, tracking_error(run.log))
        assert math.isclose(float(np.sqrt(np.mean(err**2))), run.metrics["rmse_m"],
                            rel_tol=1e-12)
        assert float(np.max(err)) == run.metrics["max_error_m"]
        inside = (run.log.t >= 1.0) & (run.log.t <= 2.0)
        direct = np.linalg.norm(run.log.p_e[inside] - run.log.p_ref[inside], axis=1).max()
        assert fig["data"][name]["peak_in_window_m"] == pytest.approx(direct, rel=1e-12)


def _believed(run) -> Barrier:
    belief = tuple(float(v) for v in run.realization.obstacle_belief)
    return Barrier(belief, run.scenario.obstacle.radius, run.scenario.obstacle.safety_distance)


def _binding_steps(run, gamma: float, margin: float) -> np.ndarray:
    """An outside oracle of a CBF filter's binding steps: a . u = b to solver accuracy.

    a = grad h(q), b = -gamma (h(q) - d_m) at the measured q and the believed obstacle: the
    filter moves u_nom only onto that boundary, else |a . u - b| >= 1e-3 m/s on `paper`.
    """
    barrier, q = _believed(run), run.log.q_measured
    residual = np.einsum("ij,ij->i", barrier.gradient(q), run.log.u) + gamma * (
        barrier.h(q) - margin)
    return np.abs(residual) < 1e-6


def test_torque_figure_marks_what_the_controllers_logged(runs_and_controllers,
                                                        tmp_path) -> None:
    runs, controllers = runs_and_controllers
    fig = plot_torque_surfaces(runs, tmp_path / "tau")
    _files_ok(fig)
    data = fig["data"]
    for name, run in runs.items():
        np.testing.assert_array_equal(data[name]["tau_norm_nm"],
                                      np.linalg.norm(run.log.tau, axis=1))
        np.testing.assert_array_equal(data[name]["clearance_m"], run.log.clearance)
    # the CBF's binding steps are the filter's own, as it logged them, and its own count
    active = data["mu_cbf"]["safety_active"]
    np.testing.assert_array_equal(active, runs["mu_cbf"].log.safety_active)
    assert active.sum() == controllers["mu_cbf"].stats.active > 0
    np.testing.assert_array_equal(active, _binding_steps(runs["mu_cbf"], DEFAULT_GAMMA_CBF,
                                                         DEFAULT_DISTANCE_MARGIN))
    assert data["mu_cbf"]["activity_kind"] == "CBF constraint binding"
    # DSA-mu: active exactly where its safety input is non-zero
    run = runs["dsa_mu"]
    ring = _believed(run).ring_radius
    belief = tuple(float(v) for v in run.realization.obstacle_belief)
    nonzero = np.array([any(s != 0.0 for s in safety_signal(q, belief, ring, 0.03)[:3])
                        for q in run.log.q_measured])
    np.testing.assert_array_equal(data["dsa_mu"]["safety_active"], nonzero)
    assert data["dsa_mu"]["activity_kind"] == "safety signal on (h < 30 mm)"
    assert nonzero.any() and data["mu"]["safety_active"] is None
    assert data["mu"]["activity_kind"] is None
    given = plot_torque_surfaces(runs, tmp_path / "tau2", ["mu"],
                                 activity={"mu": np.ones(len(runs["mu"].log.t), bool)})
    assert given["data"]["mu"]["activity_kind"] == "given"


@pytest.fixture(scope="module")
def knob_runs(scenario):
    """A knob value and the two anti-windup cascades (each with its own filter to count)."""
    out = {}
    for name in ("mu_cbf@0.02", "mu_cbf_aw", "mu_cbf_bc"):
        controller = make_controller(name)
        out[name] = controller, simulate(scenario, controller, seed=1)
    return out


def test_torque_figure_marks_a_knob_value_and_every_cascade(knob_runs, tmp_path) -> None:
    """What a name says nothing about: the knob's margin, the cascades not named ``*_cbf``."""
    fig = plot_torque_surfaces({n: r for n, (_, r) in knob_runs.items()}, tmp_path / "knobs")
    for name, (controller, run) in knob_runs.items():
        got = fig["data"][name]["safety_active"]
        assert got is not None and got.sum() == controller.stats.active > 0, name
        assert logged_activity(run)[1] == fig["data"][name]["activity_kind"]
    controller, run = knob_runs["mu_cbf@0.02"]
    got = fig["data"]["mu_cbf@0.02"]["safety_active"]
    assert controller.distance_margin == 0.02
    # the filter bound where its own margin says (the oracle at d_m = 2 cm) ...
    np.testing.assert_array_equal(got, _binding_steps(run, DEFAULT_GAMMA_CBF, 0.02))
    # ... which is not where the default margin would put it (the old re-derivation)
    default = _binding_steps(run, DEFAULT_GAMMA_CBF, DEFAULT_DISTANCE_MARGIN)
    assert int(np.sum(default != got)) > 100 and default.sum() < got.sum()


def test_safe_set_grid_is_the_barrier(scenario, tmp_path) -> None:
    fig = plot_safe_set(scenario, tmp_path / "safe", n_grid=201)
    _files_ok(fig)
    x, y, h = fig["data"]["x_m"], fig["data"]["y_m"], fig["data"]["h_m"]
    barrier = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (50, 3))
    p = forward_kinematics(q)
    i, j = np.abs(y[:, None] - p[:, 1]).argmin(0), np.abs(x[:, None] - p[:, 0]).argmin(0)
    step = float(x[1] - x[0])
    assert np.all(np.abs(h[i, j] - barrier.h(q)) <= step)  # grid point within step/sqrt 2
    assert fig["data"]["reachable"][i, j].all()
    assert float(h.min()) == pytest.approx(-barrier.ring_radius, abs=step)


def test_mu_bounds_plot_the_analysis_rows(tmp_path) -> None:
    omega = np.logspace(-2, 4, 40)
    rows = [{"design": d, "mu_upper": (s * np.sin(omega / 7) ** 2 + 0.1).tolist(),
             "mu_lower": (0.9 * s * np.sin(omega / 7) ** 2).tolist()} for d, s in
            (("mu", 0.8), ("dsa_mu", 0.6))]
    fig = plot_mu_bounds({"omega": omega.tolist(), "designs": rows}, tmp_path / "mu")
    _files_ok(fig)
    for row in rows:
        got = fig["data"][row["design"]]
        np.testing.assert_array_equal(got["mu_upper"], row["mu_upper"])
        np.testing.assert_array_equal(got["omega_rad_s"], omega)
        assert got["mu_upper_peak"] == max(row["mu_upper"])
    with pytest.raises(FigureError, match="mu_upper and mu_lower of length 39"):
        plot_mu_bounds({"omega": omega[:-1].tolist(), "designs": rows}, tmp_path / "bad")


def test_mu_bounds_from_a_stored_design(tmp_path) -> None:
    from testbed.design.analysis import GRID, design_robustness

    row = design_robustness("mu")
    fig = plot_mu_bounds({"mu": row}, tmp_path / "mu_real")
    np.testing.assert_array_equal(fig["data"]["mu"]["omega_rad_s"], GRID)
    assert fig["data"]["mu"]["mu_upper_peak"] == pytest.approx(row["mu_upper_peak"], rel=1e-9)


def test_monte_carlo_histograms_take_rows_or_a_dataframe(tmp_path) -> None:
    rows = [{"controller": c, "run": i, "rmse_m": 0.01 * (i + 1) + k, "min_clearance_m":
             0.05 + 0.001 * i} for k, c in enumerate(("a", "b")) for i in range(10)]
    rows += [{"controller": "b", "run": 10, "rmse_m": None, "min_clearance_m": float("nan")}]
    fig = plot_monte_carlo(rows, tmp_path / "mc")
    _files_ok(fig)
    assert fig["data"]["a"]["n_runs"] == 10 and fig["data"]["b"]["n_missing"] == 1
    np.testing.assert_array_equal(fig["data"]["b"]["rmse_m"],
                                  [r["rmse_m"] for r in rows[10:20]])
    frame = plot_monte_carlo(pd.DataFrame(rows), tmp_path / "mc_df")
    for c in ("a", "b"):
        np.testing.assert_array_equal(frame["data"][c]["min_clearance_m"],
                                      fig["data"][c]["min_clearance_m"])
    with pytest.raises(FigureError, match="'controller' key"):
        plot_monte_carlo([{"rmse_m": 1.0}], tmp_path / "bad")


def test_make_all_figures_writes_every_figure(runs, tmp_path) -> None:
    omega = np.logspace(-2, 4, 10).tolist()
    robustness = {"omega": omega, "designs": [{"design": "mu", "mu_upper": [0.5] * 10,
                                               "mu_lower": [0.4] * 10}]}
    rows = [dict(run.metrics) for run in runs.values()]
    figures = make_all_figures(runs, robustness, rows, tmp_path / "all")
    assert set(figures) == {"fig2_paths", "fig3_safe_set", "fig7_barrier", "fig8_mu_bounds",
                            "fig9_torque", "fig10_tracking_error", "mc_histograms"}
    for fig in figures.values():
        _files_ok(fig)
    for name, run in runs.items():
        assert figures["mc_histograms"]["data"][name]["rmse_m"][0] == run.metrics["rmse_m"]
        assert float(np.min(figures["fig7_barrier"]["data"][name]["h_m"])) == run.metrics[
            "min_h_m"]
    only_runs = make_all_figures({"mu": runs["mu"]}, None, None, tmp_path / "some")
    assert "fig8_mu_bounds" not in only_runs and "mc_histograms" not in only_runs
    with pytest.raises(FigureError, match="runs for"):
        plot_paths({"mu": runs["mu"]}, tmp_path / "missing")
