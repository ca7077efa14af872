"""The synthesized designs: hinf, mu, dsa_mu, dsa_mu_literal (Algorithm 1 and ours), dsa_mu_task.

``dsa_mu_tv`` is ``dsa_mu_task``'s plant synthesized against the time-varying certificate (D-K
with constant D on Delta_Theta and Delta_J, :mod:`testbed.design.certificates`).

Every design is continuous-time on the identified plant (exact ZOH inverse of the N4SID model),
then discretized at 1 ms by Tustin and stored as an LTI controller: inputs
``tracking_error`` (q_d - q) plus, for the safety-signal designs, the ``safety_signal``;
feedforward qdot_d. Weights and their rationale: docs/formulation.md, section 6 and
"dsa_mu_task" (:mod:`testbed.design.velocity.task`, its checks
:mod:`testbed.design.velocity.certificate`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.lti.spec import LTISpec
from controllers.mpc.store import PREDICTION_MODEL_FILE, save_prediction_model
from controllers.robust import hinfsyn_verified, musyn
from controllers.robust.errors import SynthesisError
from controllers.robust.structure.lft import lft_lower
from controllers.robust.structure.ucover import ucover
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.design.certificates import time_varying_bounds
from testbed.design.identify import (
    collect_data,
    identification_scenario,
    identify_outer_loop,
    plant_hash,
)
from testbed.design.plants import (
    GeneralizedPlant,
    SafetyWeights,
    TrackingWeights,
    mixed_sensitivity,
    robust_tracking,
    safety_augmented,
    safety_augmented_literal,
)
from testbed.design.records import cover_record, dk_record
from testbed.design.stored import Design, DesignContext, jsonable, save_design
from testbed.design.uncertainty import (
    COVER_GRID,
    COVER_ORDER,
    barrier_linearization,
    barrier_residual,
    plant_family,
    to_continuous,
)
from testbed.design.velocity.certificate import finish_task
from testbed.design.velocity.task import TaskDesignConfig, task_map, task_safety_plant
from testbed.scenarios import SCENARIOS, Scenario
from testbed.scenarios.regime import regime_name

DESIGNS: tuple[str, ...] = ("hinf", "mu", "dsa_mu", "dsa_mu_literal", "dsa_mu_task",
                            "dsa_mu_tv")
#: The designs whose controller also reads the safety signal.
SAFETY_SIGNAL_DESIGNS: tuple[str, ...] = ("dsa_mu", "dsa_mu_task", "dsa_mu_tv")
#: The designs on the task-space SAGP (:mod:`testbed.design.velocity.task`).
TASK_DESIGNS: tuple[str, ...] = ("dsa_mu_task", "dsa_mu_tv")
#: Activation level h_act of the safety signal [m].
ACTIVATION_M = 0.03
#: CBF rate alpha of the literal SAGP, psi = L_g h u + alpha h [1/s].
LITERAL_CBF_RATE = 5.0


@dataclass(frozen=True)
class DesignConfig:
    """Everything the designs are tuned by (stored in every sidecar)."""

    tracking: TrackingWeights = field(
        default_factory=lambda: TrackingWeights(low_frequency=1e-2, reference=0.01)
    )
    safety: SafetyWeights = field(default_factory=lambda: SafetyWeights(leak=5.0, gain=500.0))
    activation_m: float = ACTIVATION_M
    literal_cbf_rate: float = LITERAL_CBF_RATE
    max_iter: int = 4
    fit_order: int = 3
    localization_std_m: float = 0.005
    task: TaskDesignConfig = field(default_factory=TaskDesignConfig)
    tv: TaskDesignConfig = field(default_factory=lambda: TaskDesignConfig(
        max_iter=10, time_varying_blocks=(1, 2)))

    def task_config(self, name: str) -> TaskDesignConfig:
        """The task-space configuration of ``dsa_mu_task`` or ``dsa_mu_tv``."""
        return self.tv if name == "dsa_mu_tv" else self.task


def prepare(scenario: Scenario | None = None) -> DesignContext:
    """Identify the plant, cover the +-20 % family, linearize the barrier."""
    scenario = scenario or SCENARIOS.get("paper")
    plant_d = identify_outer_loop(collect_data(identification_scenario(scenario)))
    family = plant_family(plant_d, scenario, COVER_GRID, spread=scenario.uncertainty.spread)
    cover = ucover(family.nominal, family.responses, COVER_GRID, order=COVER_ORDER, side="input")
    return DesignContext(
        scenario=scenario, plant_discrete=plant_d, plant=to_continuous(plant_d), cover=cover,
        barrier=barrier_linearization(scenario), plant_hash=plant_hash(plant_d),
    )


def generalized_plant(name: str, ctx: DesignContext, cfg: DesignConfig) -> GeneralizedPlant:
    """The generalized plant of design ``name``."""
    w_i = ctx.cover_weight
    if name == "hinf":
        return mixed_sensitivity(ctx.plant, cfg.tracking)
    if name == "mu":
        return robust_tracking(ctx.plant, w_i, cfg.tracking)
    if name in TASK_DESIGNS:
        t = cfg.task_config(name)
        return task_safety_plant(ctx.plant, w_i, t.tracking, t.safety, ctx.barrier,
                                 task_map(ctx.barrier.q, t.task_scale), t.cover_weight())
    residual = barrier_residual(ctx.scenario, cfg.activation_m, cfg.localization_std_m)
    safety = dataclasses.replace(cfg.safety, gradient_error=residual)
    if name == "dsa_mu":
        return safety_augmented(ctx.plant, w_i, cfg.tracking, safety, ctx.barrier)
    if name == "dsa_mu_literal":
        return safety_augmented_literal(ctx.plant, w_i, cfg.tracking, safety, ctx.barrier,
                                        cfg.literal_cbf_rate)
    raise SynthesisError(f"unknown design {name!r}; valid: {', '.join(DESIGNS)}")


def synthesize(name: str, ctx: DesignContext, cfg: DesignConfig | None = None,
               verbose: bool = True) -> Design:
    """Run the synthesis of design ``name`` and discretize the controller."""
    cfg = cfg or DesignConfig()
    gp = generalized_plant(name, ctx, cfg)
    start = time.perf_counter()
    info: dict[str, Any] = {"design": name, "blk": gp.blk, "nmeas": gp.nmeas, "ncon": gp.ncon}
    k, omega = _synthesis_step(name, gp, cfg, info, verbose)
    inputs: tuple[str, ...] = ("tracking_error",)
    params: dict[str, dict[str, float]] = {}
    weights = {key: v for key, v in dataclasses.asdict(cfg).items() if key not in ("task", "tv")}
    if name in TASK_DESIGNS:
        task = cfg.task_config(name)
        k, omega, checks = finish_task(k, gp, ctx.plant, ctx.scenario, ctx.barrier, task)
        info.update(checks, dk_mu_peak=info["mu_peak"])
        weights = dataclasses.asdict(task)
        if task.time_varying_blocks:
            info["time_varying_certificate"] = _tv_record(k, gp, omega, task, checks)
    info["seconds"] = time.perf_counter() - start
    if name in SAFETY_SIGNAL_DESIGNS:
        inputs = ("tracking_error", "safety_signal")
        h_act = info["activation_m"] if name in TASK_DESIGNS else cfg.activation_m
        params = {"safety_signal": {"activation_m": h_act}}
    info.update(
        weights=jsonable(weights),
        cover=cover_record(ctx.cover),
        barrier={"gradient": ctx.barrier.gradient.tolist(),
                 "direction": ctx.barrier.direction.tolist(), "q": ctx.barrier.q.tolist(),
                 "h": ctx.barrier.h},
        discretization=f"Tustin (bilinear), dt = {CONTROL_PERIOD_S} s",
        continuous_order=int(k.nstates),
    )
    kd = ct.sample_system(k, CONTROL_PERIOD_S, method="bilinear")
    spec = LTISpec(
        A=kd.A, B=kd.B, C=kd.C, D=kd.D, dt=CONTROL_PERIOD_S, name=name,
        command_level="velocity", inputs=inputs, feedforward="reference_velocity",
        input_params=params, metadata={"plant_hash": ctx.plant_hash, "synthesis": jsonable(info),
                                       "regime": regime_name(ctx.scenario)},
    )
    closed = lft_lower(gp.P, k)
    return Design(name=name, generalized=gp, K=k, spec=spec, closed_loop=closed, omega=omega,
                  synthesis=info)


def _tv_record(k: ct.StateSpace, gp: GeneralizedPlant, omega: np.ndarray,
               task: TaskDesignConfig, checks: dict[str, Any]) -> dict[str, Any]:
    """The time-varying bounds of the final controller on the certificate grid (sidecar).

    ``rs_certified`` / ``rp_certified``: the bound below 1 and W_J covering the measured loop
    error (the Delta_J block's size is only as good as its cover, as for ``certified``).
    """
    closed = lft_lower(gp.P, k)
    assert isinstance(closed, ct.StateSpace)
    bounds = time_varying_bounds(closed, gp.blk, omega, task.time_varying_blocks)
    covered = checks["jacobian_cover"]["measured_over_weight"] <= 1.0
    return {**bounds, "time_varying_blocks": list(task.time_varying_blocks),
            "rs_certified": bool(bounds["tv_rs"] < 1.0 and covered),  # type: ignore[operator]
            "rp_certified": bool(bounds["tv_rp"] < 1.0 and covered)}  # type: ignore[operator]


def _synthesis_step(name: str, gp: GeneralizedPlant, cfg: DesignConfig, info: dict[str, Any],
                    verbose: bool) -> tuple[ct.StateSpace, np.ndarray]:
    """H-inf (hinf) or D-K (the others): the continuous controller and its grid; fills info."""
    if name == "hinf":
        # With the reference as the only exogenous input the filter Riccati solution is Y = 0,
        # which SLICOT reports as rcond(Y) = 0; candidates are still verified by closed-loop
        # poles and the ab13dd norm.
        result = hinfsyn_verified(gp.P, gp.nmeas, gp.ncon, rcond_min=0.0)
        info.update(method="hinfsyn_verified (sb10fd bisection)", gamma=result.gamma,
                    mu_peak=result.gamma, history=[])
        return result.K, np.logspace(-2, 4, 300)
    if verbose:
        print(f"D-K iteration: {name}")
    task = cfg.task_config(name) if name in TASK_DESIGNS else None
    held = task.time_varying_blocks if task and task.time_varying_blocks else None
    mres = musyn(gp.P, gp.nmeas, gp.ncon, gp.blk,
                 omega=task.dk_omega() if task else None,
                 max_iter=task.max_iter if task else cfg.max_iter,
                 fit_order=task.fit_order if task else cfg.fit_order, verbose=verbose,
                 constant_blocks=held)
    method = "musyn (D-K, sb10fd K step, ab13md D step, sb10yd fits)"
    if held:
        method += f"; constant D on BLK rows {list(held)} (time-varying blocks)"
    info.update(method=method, **dk_record(mres))
    return mres.K, np.asarray(mres.omega)


def synthesize_all(names: tuple[str, ...] = DESIGNS, directory: str | Path | None = None,
                   cfg: DesignConfig | None = None, verbose: bool = True) -> dict[str, float]:
    """Synthesize and store ``names``; returns the wall time of each stage [s]."""
    from controllers.registry import SYNTHESIZED_DIR

    unknown = [n for n in names if n not in DESIGNS]
    if unknown:
        raise SynthesisError(f"unknown design(s) {unknown}; valid: {', '.join(DESIGNS)}")
    directory = Path(directory) if directory is not None else SYNTHESIZED_DIR
    timings: dict[str, float] = {}
    start = time.perf_counter()
    if verbose:
        print("identifying the outer loop, covering the +-20 % family ...", flush=True)
    ctx = prepare()
    model_path = save_prediction_model(ctx.plant_discrete, directory / PREDICTION_MODEL_FILE)
    if verbose:
        print(f"MPC prediction model -> {model_path}", flush=True)
    timings["prepare"] = time.perf_counter() - start
    for name in names:
        t0 = time.perf_counter()
        design = synthesize(name, ctx, cfg, verbose=verbose)
        paths = save_design(design, directory)
        timings[name] = time.perf_counter() - t0
        if verbose:
            print(f"{name}: mu peak {design.synthesis['mu_peak']:.4f}, gamma "
                  f"{design.synthesis['gamma']:.4f}, order {design.spec.order}, "
                  f"{timings[name]:.1f} s -> {', '.join(str(p) for p in paths)}", flush=True)
    timings["total"] = time.perf_counter() - start
    return timings
