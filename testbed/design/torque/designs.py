"""Synthesize one torque-level design (``hinf``, ``mu``, ``dsa_mu``, ``dsa_mu_task``) into a record.

The generalized plants are :mod:`testbed.design.torque.plants`'; the result is a
:class:`testbed.design.velocity.designs.Design` whose spec runs through
:class:`controllers.lti.inverse_dynamics.InverseDynamics`: inputs ``tracking_error``,
``velocity_error`` (and ``safety_signal``), ``command_level = "torque"``, no feedforward
(qddot_d is added by the law), the transform T in ``synthesis.acceleration_transform``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import control as ct
import numpy as np

from controllers.lti.inverse_dynamics import TRANSFORM_KEY
from controllers.lti.spec import LTISpec
from controllers.robust import hinfsyn_verified, musyn
from controllers.robust.errors import SynthesisError
from controllers.robust.structure.lft import lft_lower
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array
from testbed.design.plants import GeneralizedPlant, SafetyWeights
from testbed.design.records import cover_record, dk_record
from testbed.design.stored import Design, DesignContext, jsonable
from testbed.design.torque.plants import (
    FeedbackResidual,
    TorqueWeights,
    disturbance_bound,
    torque_performance,
    torque_safety,
    torque_tracking,
)
from testbed.design.uncertainty import barrier_residual
from testbed.design.velocity.designs import ACTIVATION_M, SAFETY_SIGNAL_DESIGNS, DesignConfig
from testbed.design.velocity.task import task_map
from testbed.scenarios.regime import regime_name

#: The torque-level designs.
TORQUE_DESIGNS: tuple[str, ...] = ("hinf", "mu", "dsa_mu", "dsa_mu_task")
#: D-K iterations and D-fit order of the torque designs.
MAX_ITER, FIT_ORDER = 4, 3
#: ``dsa_mu``'s tracking bandwidth [rad/s] and safety weight W_s. At ``mu``'s 30 rad/s the
#: tracking loop is too stiff for the safety signal to move the arm (W_s = 200: mu 0.92, min h
#: -13.7 mm on `paper_torque`; W_s = 500: mu 1.43); at 10 rad/s, W_s = 300 gives mu 0.86 and
#: min h +4.1 mm at the four mass corners (W_s = 1000: mu 1.38).
DSA_BANDWIDTH, DSA_SAFETY_GAIN = 10.0, 300.0
#: h_act [m] per safety design. ``dsa_mu_task`` (``dsa_mu`` with W_p on T e, T = diag(2, 2, 1)
#: J_task(q_0), as the velocity level's task-space weight) at 30 mm: min h -0.74 mm on
#: `paper_torque` seed 0 at the mass corners; 32.5 mm: +0.34; 35 mm: +1.42 (RMSE 12.05 mm).
ACTIVATION: dict[str, float] = {"dsa_mu": ACTIVATION_M, "dsa_mu_task": 0.035}


def default_weights(name: str) -> TorqueWeights:
    """The torque-level specification of design ``name`` (``dsa_mu``: :data:`DSA_BANDWIDTH`)."""
    w = TorqueWeights()
    if name not in SAFETY_SIGNAL_DESIGNS:
        return w
    return dataclasses.replace(w, tracking=dataclasses.replace(w.tracking,
                                                               bandwidth=DSA_BANDWIDTH))


def dsa_safety(ctx: DesignContext) -> SafetyWeights:
    """``dsa_mu``'s safety weights: the velocity level's, W_s = :data:`DSA_SAFETY_GAIN`."""
    cfg = DesignConfig()
    residual = barrier_residual(ctx.scenario, cfg.activation_m, cfg.localization_std_m)
    return dataclasses.replace(cfg.safety, gradient_error=residual, gain=DSA_SAFETY_GAIN)


def torque_plant(name: str, ctx: DesignContext, w: TorqueWeights, d_gain: float,
                 feedback: float) -> GeneralizedPlant:
    """The generalized plant of torque design ``name`` (safety weights: the velocity level's).

    ``d_gain``: W_d [u units]; ``feedback``: W_k of Delta_k [u units per rad].
    """
    if name == "hinf":
        return torque_performance(ctx.plant, w, d_gain)
    if name == "mu":
        return torque_tracking(ctx.plant, ctx.cover_weight, w, d_gain, feedback)
    if name in SAFETY_SIGNAL_DESIGNS:
        task = task_map(ctx.barrier.q) if name == "dsa_mu_task" else None
        return torque_safety(ctx.plant, ctx.cover_weight, w, d_gain, feedback, dsa_safety(ctx),
                             ctx.barrier, task)
    raise SynthesisError(f"unknown torque design {name!r}; valid: {', '.join(TORQUE_DESIGNS)}")


def synthesize_torque_design(name: str, ctx: DesignContext, transform: Array,
                             residual: FeedbackResidual, weights: TorqueWeights | None = None,
                             verbose: bool = True) -> Design:
    """H-inf (``hinf``) or D-K (the others) on the torque-level plant; Tustin at 1 kHz.

    ``residual``: Delta_k of the cover (:func:`testbed.design.torque.plants.feedback_residual`).
    """
    w = weights or default_weights(name)
    d_gain = w.disturbance if w.disturbance is not None else disturbance_bound(ctx.scenario,
                                                                              transform)
    gp = torque_plant(name, ctx, w, d_gain, residual.bound)
    start = time.perf_counter()
    info: dict[str, Any] = {"design": name, "blk": gp.blk, "nmeas": gp.nmeas, "ncon": gp.ncon,
                            "disturbance_gain": d_gain, "feedback_cover": residual.bound}
    if name == "hinf":
        result = hinfsyn_verified(gp.P, gp.nmeas, gp.ncon)
        k, omega = result.K, np.logspace(-2, 4, 300)
        info.update(method="hinfsyn_verified (sb10fd bisection)", gamma=result.gamma,
                    mu_peak=result.gamma, history=[])
    else:
        if verbose:
            print(f"D-K iteration: {name} (torque level)")
        res = musyn(gp.P, gp.nmeas, gp.ncon, gp.blk, max_iter=MAX_ITER, fit_order=FIT_ORDER,
                    verbose=verbose)
        k, omega = res.K, np.asarray(res.omega)
        info.update(method="musyn (D-K)", **dk_record(res))
    info["seconds"] = time.perf_counter() - start
    return design_record(name, ctx, gp, k, omega, transform, w, info)


def design_record(name: str, ctx: DesignContext, gp: GeneralizedPlant, k: ct.StateSpace,
                  omega: Array, transform: Array, w: TorqueWeights, info: dict[str, Any]
                  ) -> Design:
    """The torque design ``name`` of the continuous K on ``gp``: Tustin at 1 kHz, its sidecar.

    ``info`` (the synthesis record) gets the weights, the cover, T and the output law.
    """
    inputs: tuple[str, ...] = ("tracking_error", "velocity_error")
    params: dict[str, dict[str, float]] = {}
    if name in SAFETY_SIGNAL_DESIGNS:
        inputs += ("safety_signal",)
        params = {"safety_signal": {"activation_m": ACTIVATION[name]}}
        info["safety_weights"] = jsonable(dataclasses.asdict(dsa_safety(ctx)))
    info.update(
        weights=jsonable(dataclasses.asdict(w)), continuous_order=int(k.nstates),
        cover=cover_record(ctx.cover),
        discretization=f"Tustin (bilinear), dt = {CONTROL_PERIOD_S} s",
        **{TRANSFORM_KEY: np.asarray(transform).tolist()},
        output="u; tau = M0(q) (qddot_d + T u) + c0(q, qdot), T = acceleration_transform "
               "(controllers/lti/inverse_dynamics.py)")
    kd = ct.sample_system(k, CONTROL_PERIOD_S, method="bilinear")
    spec = LTISpec(A=kd.A, B=kd.B, C=kd.C, D=kd.D, dt=CONTROL_PERIOD_S, name=name,
                   command_level="torque", inputs=inputs, feedforward=None, input_params=params,
                   metadata={"plant_hash": ctx.plant_hash, "synthesis": jsonable(info),
                             "regime": regime_name(ctx.scenario)})
    return Design(name=name, generalized=gp, K=k, spec=spec, closed_loop=lft_lower(gp.P, k),
                  omega=omega, synthesis=info)
