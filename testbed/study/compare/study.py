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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from testbed.scenarios import Scenario, Uncertainty
from testbed.study.compare.mc_stats import mc_stats
from testbed.study.compare.smoothness import matched_margins, smoothness
from testbed.study.fmt import jsonable

#: The controllers of Sec. V (CTC, MPC, H-inf, mu, cascaded mu-CBF, DSA-mu) and our ablation.
PAPER_CONTROLLERS: tuple[str, ...] = ("ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu",
                                      "dsa_mu_literal")
#: The study's default controllers: the paper's, the strongest DSA-mu and cascade, and the static
#: repulsive law (a control experiment; ``mpc_task`` and ``mu_proj`` are in the frontier).
STUDY_CONTROLLERS: tuple[str, ...] = (*PAPER_CONTROLLERS, "dsa_mu_task", "mu_cbf_aw",
                                      "pd_repulsive")
#: Success threshold: RMSE < FACTOR * RMSE_safe + settle_band (module docstring).
SUCCESS_FACTOR = 2.0
#: Monte Carlo runs per controller of the comparison by default, the one count of this study
#: kind (``compare``, ``reproduce``, a new ``montecarlo`` campaign; the paper's: ``--runs 1000``).
MONTE_CARLO_RUNS = 200
#: The controllers of the noise-free smoothness runs (Fig. 9 claims), those that can be built.
SMOOTHNESS_CONTROLLERS: tuple[str, ...] = ("mu", "mu_cbf", "mu_cbf_aw", "dsa_mu", "dsa_mu_task")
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
    from testbed.campaign.spec import throughput_chunk_size

    spec = CampaignSpec(scenario=scenario, controllers=tuple(controllers), runs=runs, seed=seed,
                        chunk_size=throughput_chunk_size(runs))
    run_campaign(out, spec, resume=(out / MANIFEST).exists(), executor=LocalExecutor(workers),
                 progress=progress, warn=lambda _msg: None)
    return read_results(out).to_pylist()


def _single_runs(scenario: Scenario, controllers: Sequence[str], seed: int,
                 timing_seeds: Sequence[int]) -> tuple[dict[str, Any], ...]:
    """Per controller: the seeded run with its degradation, its uncertainty-free twin, timing.

    The per-call timing is pooled over ``timing_seeds``.
    """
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
    return single, free_rows, cpu


def _definitions(scenario: Scenario, safe_rmse: float, threshold: float) -> dict[str, Any]:
    """The study's definitions as written into ``comparison.json`` (lengths in m)."""
    return {
        "uncertainty_free": "same scenario and seed, uncertainty mode none",
        "degradation_pct": "100 (RMSE - RMSE_uncertainty_free) / RMSE_uncertainty_free, "
                           "signed: an RMSE increase is positive",
        "safety_induced_rmse_m": safe_rmse,
        "success_threshold_m": threshold,
        "success_rule": f"no failure, no divergence, no collision, min h >= 0, RMSE < "
                        f"{SUCCESS_FACTOR:g} x safety-induced RMSE + settle band "
                        f"({scenario.settle_band_m} m)",
    }


def _buildable(name: str) -> bool:
    from controllers.registry import resolve_controller
    from testbed.errors import ControllerError

    try:
        resolve_controller(name)
    except ControllerError:
        return False
    return True


def run_study(scenario: Scenario, controllers: Sequence[str], out: str | Path, *,
              runs: int = MONTE_CARLO_RUNS, seed: int = 0,
              timing_seeds: Sequence[int] = DEFAULT_TIMING_SEEDS,
              workers: int | None = None, progress: bool = False,
              matched: Mapping[str, Any] | None = None,
              theorems: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run the whole study, write ``out/comparison.json`` and ``out/comparison.md``.

    ``matched`` is the data of the matched-safety study on the same scenario
    (:func:`testbed.study.frontier.matched.study.matched_study`); the ledger's claims at
    matched safety read it (without it they are "not comparable"), and the noise-free
    smoothness runs put each design at its matched knob value
    (:mod:`testbed.study.compare.smoothness`). ``theorems`` is the theorems' checks
    (:func:`testbed.study.theorems.record.theorems_record`), which the ledger's theorem lines
    read.
    """
    from controllers.registry import resolve_controller
    from testbed.study.ledger import build_ledger, render_markdown

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in controllers:
        resolve_controller(name)  # unknown names fail before anything runs
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    single, free_rows, cpu = _single_runs(scenario, controllers, seed, timing_seeds)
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
    t3 = time.perf_counter()
    quiet = smoothness(scenario, [n for n in SMOOTHNESS_CONTROLLERS if _buildable(n)],
                       matched_margins(matched), seed=seed)
    wall["smoothness_s"] = time.perf_counter() - t3
    wall["total_s"] = time.perf_counter() - t0
    result: dict[str, Any] = {
        "scenario": scenario.to_dict(), "seed": seed, "runs": runs,
        "controllers": list(controllers), "timing_seeds": list(timing_seeds),
        "definitions": _definitions(scenario, safe_rmse, threshold),
        "single": single, "uncertainty_free": free_rows, "robustness": rob,
        "cpu_single_run": cpu, "table_v": table_v, "wall_s": wall,
        "smoothness": quiet,
    }
    if matched is not None:
        result["matched"] = dict(matched)
    if theorems is not None:
        result["theorems"] = dict(theorems)
    result["ledger"] = build_ledger(result)
    text = json.dumps(result, indent=1, default=functools.partial(jsonable, strict=True))
    (out / "comparison.json").write_text(text + "\n")
    (out / "comparison.md").write_text(render_markdown(result))
    return result
