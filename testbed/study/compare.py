"""The comparison study of Sec. V: Tables II, IV and V measured in MuJoCo, plus the claims ledger.

``python -m testbed compare --scenario paper --out DIR --runs N`` runs, for every controller:

- one seeded run of the scenario (Table II; Table IV's RMSE, max error, settling time), and the
  same seed on the scenario's *uncertainty-free variant* (uncertainty mode ``none``, everything
  else, noise and obstacle-belief draws included, unchanged) for the performance degradation
  ``100 (RMSE - RMSE_free) / RMSE_free`` [%];
- robust stability from the stored designs' mu analysis (:mod:`testbed.design.analysis`);
- a Monte Carlo of N seeded realizations through the campaign engine (:mod:`testbed.campaign`,
  stored and resumable under ``DIR/montecarlo_N/``) for Table V;
- single-run controller timing (``simulate`` on a few seeds, per-call wall time), because the
  lockstep campaign rows hold a per-run share of a batched step, not a per-call time.

Success (Table V): no divergence, no failure, no collision, no safety violation (min h >= 0,
the task's "minimum safety distance at all times"; the paper's Table II counts h < 0 as a
collision) and RMSE < ``2 RMSE_safe + settle_band``, where RMSE_safe is the RMSE of the closest
safe path, sqrt(mean_t max(0, -h_ref(t))^2): no controller that keeps h >= 0 can track better
than that. The factor 2 (for the transients onto and off the detour) and the band were fixed
before any Monte Carlo result was seen (the seed-0 single-run RMSEs were known). The issue's
literal criterion (no collision, no divergence, RMSE under the threshold) is reported beside
it, and the success rate at other factors as a sensitivity table.

The per-run function :func:`study_run` is pure: (scenario, controller, seed) -> metrics.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from testbed.scenarios import Scenario, Uncertainty
from testbed.study.fmt import jsonable

#: The controllers of Sec. V (CTC, MPC, H-inf, mu, cascaded mu-CBF, DSA-mu) and our ablation.
PAPER_CONTROLLERS: tuple[str, ...] = ("ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu",
                                      "dsa_mu_literal")
#: Success threshold: RMSE < FACTOR * RMSE_safe + settle_band (module docstring).
SUCCESS_FACTOR = 2.0
#: Factors of the sensitivity table of the success rate.
SENSITIVITY_FACTORS: tuple[float, ...] = (1.5, 2.0, 3.0, 4.0)
#: Seeds of the single-run timing (per-call controller wall time).
DEFAULT_TIMING_SEEDS: tuple[int, ...] = (0, 1, 2)
#: Controllers with a stored mu analysis (``controllers/synthesized/NAME.plant.npz``).
ANALYSED = ("hinf", "mu", "dsa_mu", "dsa_mu_literal")
_NOT_ANALYSED = {
    "ctc": "not analysed: nonlinear torque-level law (M0(q) feedback linearization), "
           "no LTI loop on the identified outer-loop model",
    "mpc": "not analysed: a constrained QP per step is a nonlinear, time-varying law",
    "pd": "not analysed: no stored analysis model",
    "pd_cbf": "not analysed: no stored analysis model",
    "mu_cbf": "not analysed: the CBF-QP filter (a nonlinear projection) is outside the mu "
              "analysis; only its linear part, the mu design, is analysed",
}


def study_run(scenario: Scenario, controller: str, seed: int) -> dict[str, Any]:
    """One run's metrics, plus the largest command step and the per-call times.

    ``du_max`` is max_k ||u_{k+1} - u_k|| [rad/s or N m]; ``cpu_s`` lists the controller's
    per-call wall times [s] (for pooled timing statistics).
    """
    from controllers.registry import make_controller
    from testbed.runner import simulate

    result = simulate(scenario, make_controller(controller), seed)
    row = dict(result.metrics)
    du = np.linalg.norm(np.diff(result.log.u, axis=0), axis=1)
    row["du_max"] = float(du.max()) if du.size else 0.0
    row["cpu_s"] = result.log.cpu_s.tolist()
    return row


def uncertainty_free(scenario: Scenario) -> Scenario:
    """The same scenario with the plant at its nominal masses and inertias (mode ``none``)."""
    return dataclasses.replace(scenario, name=f"{scenario.name}/uncertainty-free",
                               uncertainty=Uncertainty(mode="none"))


def safety_induced_rmse(scenario: Scenario) -> float:
    """RMSE of the closest safe path [m]: sqrt(mean_t max(0, -h_ref(t))^2) over the run."""
    from testbed.arm.kinematics import Barrier
    from testbed.arm.model import CONTROL_PERIOD_S
    from testbed.arm.reference import sample_trajectory

    steps = int(round(scenario.duration_s / CONTROL_PERIOD_S))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    h = Barrier(scenario.obstacle_centre).h(traj.q[:steps])
    return float(np.sqrt(np.mean(np.maximum(0.0, -h) ** 2)))


def success_threshold(scenario: Scenario, factor: float = SUCCESS_FACTOR) -> float:
    """RMSE threshold of a successful run [m] (module docstring)."""
    return factor * safety_induced_rmse(scenario) + scenario.settle_band_m


def degradation_pct(rmse: float | None, rmse_free: float | None) -> float | None:
    """100 (rmse - rmse_free) / rmse_free [%], None when either is missing or rmse_free = 0."""
    if rmse is None or rmse_free is None or rmse_free <= 0:
        return None
    return 100.0 * (rmse - rmse_free) / rmse_free


def robustness(name: str) -> dict[str, Any]:
    """Robust-stability column of Table IV for one controller.

    Synthesized designs: mu over the uncertainty blocks alone, on the design's own model
    (``rs_mu_peak``, None for hinf, whose model has no Delta) and on the common classical-mu
    model (``common_rs_mu_peak``, Delta_p for every design); robust stability = the available
    peak < 1, common model first. Every other controller is not analysed (``robust_stability``
    None and a ``note`` that says why); mu_cbf does not borrow mu's result, since its CBF-QP
    filter is outside the analysis.
    """
    from testbed.design.analysis import common_robustness, design_robustness

    if name not in ANALYSED:
        return {"design": name, "robust_stability": None,
                "note": _NOT_ANALYSED.get(name, "not analysed: no stored analysis model")}
    own = design_robustness(name)
    common = common_robustness(name)
    rs = common["common_rs_mu_peak"]
    return {"design": name, "hinf_norm_Tzw": own["hinf_norm_Tzw"],
            "mu_upper_peak": own["mu_upper_peak"], "rs_mu_peak": own["rs_mu_peak"],
            "common_mu_peak": common["common_mu_peak"], "common_rs_mu_peak": rs,
            "robust_stability": bool(rs < 1.0), "note": "mu analysis, Delta_p (common model)"}


def cpu_stats(samples_s: Sequence[float]) -> dict[str, float]:
    """Mean / p95 / max of per-call wall times [ms]."""
    ms = np.asarray(samples_s, dtype=float) * 1e3
    return {"mean_ms": float(ms.mean()), "p95_ms": float(np.percentile(ms, 95)),
            "max_ms": float(ms.max()), "calls": int(ms.size)}


def monte_carlo(scenario: Scenario, controllers: Sequence[str], runs: int, out: Path, *,
                seed: int = 0, workers: int | None = None,
                progress: bool = False) -> list[dict[str, Any]]:
    """Rows of the Monte Carlo campaign in ``out`` (run now, or resumed if stored there)."""
    from testbed.campaign.run import (
        MANIFEST,
        CampaignSpec,
        LocalExecutor,
        read_results,
        run_campaign,
    )

    spec = CampaignSpec(scenario=scenario, controllers=tuple(controllers), runs=runs, seed=seed)
    run_campaign(out, spec, resume=(out / MANIFEST).exists(), executor=LocalExecutor(workers),
                 progress=progress, warn=lambda _msg: None)
    return read_results(out).to_pylist()


def mc_stats(rows: Sequence[dict[str, Any]], threshold: float,
             safe_rmse: float, band: float) -> dict[str, Any]:
    """Table V statistics of one controller's Monte Carlo rows.

    A run *failed* when its row has a ``failure`` or ``diverged``; ``failed`` counts them
    (``diverged`` the diverged among them) and ``completed`` the others. Failed runs stay in
    the denominator of every rate (collision, safety violation, success) and add no metric:
    the counts ``collisions`` and ``safety_violations`` and the RMSE, clearance and min h
    statistics are over the completed runs. No rows: every rate and statistic is None.
    """
    done = [r for r in rows if r.get("failure") is None and not r.get("diverged")]

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in done if r.get(key) is not None], dtype=float)

    def ok(r: dict[str, Any], thr: float, strict_safety: bool) -> bool:
        fine = (r.get("failure") is None and not r.get("diverged") and r.get("rmse_m") is not None
                and not r.get("collision") and r["rmse_m"] < thr)
        return bool(fine and (not strict_safety or not r.get("safety_violation")))

    def stat(f: Callable[[np.ndarray], Any], values: np.ndarray, least: int = 1) -> Any:
        return float(f(values)) if values.size >= least else None

    def rate(count: float) -> float | None:
        return float(count) / n if n else None

    n = len(rows)
    collisions = sum(bool(r.get("collision")) for r in done)
    violations = sum(bool(r.get("safety_violation")) for r in done)
    rmse, clear, min_h = col("rmse_m"), col("min_clearance_m"), col("min_h_m")
    return {
        "runs": n, "completed": len(done), "failed": n - len(done),
        "diverged": sum(bool(r.get("diverged")) for r in rows),
        "collisions": collisions, "safety_violations": violations,
        "collision_rate": rate(collisions), "safety_violation_rate": rate(violations),
        "rmse_mean_m": stat(np.mean, rmse),
        "rmse_std_m": stat(lambda v: np.std(v, ddof=1), rmse, 2),
        "rmse_p2_5_m": stat(lambda v: np.percentile(v, 2.5), rmse),
        "rmse_p97_5_m": stat(lambda v: np.percentile(v, 97.5), rmse),
        "min_clearance_min_m": stat(np.min, clear), "min_clearance_mean_m": stat(np.mean, clear),
        "min_h_min_m": stat(np.min, min_h), "min_h_mean_m": stat(np.mean, min_h),
        "tv_u_mean": stat(np.mean, col("tv_u")),
        "campaign_cpu_ms_mean": stat(np.mean, col("cpu_ms_mean")),
        "success_rate": rate(sum(ok(r, threshold, True) for r in rows)),
        "success_rate_no_collision": rate(sum(ok(r, threshold, False) for r in rows)),
        "success_sensitivity": {
            f"{f:g}": rate(sum(ok(r, f * safe_rmse + band, True) for r in rows))
            for f in SENSITIVITY_FACTORS},
    }


def run_study(scenario: Scenario, controllers: Sequence[str], out: str | Path, *,
              runs: int = 100, seed: int = 0, timing_seeds: Sequence[int] = DEFAULT_TIMING_SEEDS,
              workers: int | None = None, progress: bool = False) -> dict[str, Any]:
    """Run the whole study, write ``out/comparison.json`` and ``out/comparison.md``."""
    from controllers.registry import make_controller
    from testbed.study.ledger import build_ledger, render_markdown

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in controllers:
        make_controller(name)  # unknown names fail before anything runs
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    free = uncertainty_free(scenario)
    single, free_rows, cpu = {}, {}, {}
    for name in controllers:
        row = study_run(scenario, name, seed)
        samples = list(row.pop("cpu_s"))
        for extra in (s for s in timing_seeds if s != seed):
            samples += study_run(scenario, name, extra)["cpu_s"]
        single[name], cpu[name] = row, cpu_stats(samples)
        free_row = study_run(free, name, seed)
        free_row.pop("cpu_s")
        free_rows[name] = free_row
        row["degradation_pct"] = degradation_pct(row["rmse_m"], free_row["rmse_m"])
    wall["single_runs_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    rob = {name: robustness(name) for name in controllers}
    wall["robustness_s"] = time.perf_counter() - t1
    safe_rmse = safety_induced_rmse(scenario)
    threshold = success_threshold(scenario)
    t2 = time.perf_counter()
    rows = monte_carlo(scenario, controllers, runs, out / f"montecarlo_{runs}", seed=seed,
                       workers=workers, progress=progress)
    wall["monte_carlo_s"] = time.perf_counter() - t2
    table_v = {name: mc_stats([r for r in rows if r["controller"] == name], threshold,
                              safe_rmse, scenario.settle_band_m) for name in controllers}
    wall["total_s"] = time.perf_counter() - t0
    result: dict[str, Any] = {
        "scenario": scenario.to_dict(), "seed": seed, "runs": runs,
        "controllers": list(controllers), "timing_seeds": list(timing_seeds),
        "definitions": {
            "uncertainty_free": "same scenario and seed, uncertainty mode none",
            "degradation_pct": "100 (RMSE - RMSE_uncertainty_free) / RMSE_uncertainty_free, "
                               "signed: an RMSE increase is positive",
            "safety_induced_rmse_m": safe_rmse,
            "success_threshold_m": threshold,
            "success_rule": f"no failure, no divergence, no collision, min h >= 0, RMSE < "
                            f"{SUCCESS_FACTOR:g} x safety-induced RMSE + settle band "
                            f"({scenario.settle_band_m} m)",
        },
        "single": single, "uncertainty_free": free_rows, "robustness": rob,
        "cpu_single_run": cpu, "table_v": table_v, "wall_s": wall,
    }
    result["ledger"] = build_ledger(result)
    text = json.dumps(result, indent=1, default=functools.partial(jsonable, strict=True))
    (out / "comparison.json").write_text(text + "\n")
    (out / "comparison.md").write_text(render_markdown(result))
    return result
