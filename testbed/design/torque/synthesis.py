"""Torque-level synthesis: the designs on the arm linearized by its nominal inverse dynamics.

The design plant is u -> q with tau = M0(q) (qddot_d + T u) + c0(q, qdot)
(:mod:`controllers.lti.inverse_dynamics`: why not tau -> q directly). Its pipeline mirrors the
velocity level's (:mod:`testbed.design.velocity.designs`):

- identification: the nominal arm under that law, with a PD on the error (10 rad/s) to keep
  it on the path and a PRBS on the acceleration command, N4SID on the command deviation ->
  the position increment, integrators appended exactly (the grey box of
  :func:`testbed.design.identify.identify_outer_loop`); friction is in the data;
- cover: MuJoCo's linearization at the mass/inertia corners and interior samples
  (:func:`linearize_inverse_dynamics`: ``mjd_transitionFD`` of the perturbed arm composed
  with the nominal law's own derivative), in two parts (:func:`torque_cover`): W_I of the
  mass error above 10 rad/s and the feedback residual Delta_k (the frozen stiffness) below;
- designs (:mod:`testbed.design.torque.designs`): ``hinf``, ``mu``, ``dsa_mu`` with the
  torque-level weights (:class:`testbed.design.torque.plants.TorqueWeights`), measuring the
  velocity error too, stored with ``command_level = "torque"`` if their peak is below 1 and
  the nominal closed loop holds in MuJoCo; the identified a -> q model is stored for
  ``mpc_torque`` (:data:`ACCELERATION_MODEL_FILE`).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import control as ct
import mujoco
import numpy as np

from controllers.lti.inverse_dynamics import lti_controller
from controllers.mpc.store import ACCELERATION_MODEL_FILE, save_prediction_model
from controllers.regime_store import regime_dir
from controllers.robust.errors import SynthesisError
from controllers.robust.structure.ucover import UcoverResult, ucover
from testbed.arm.model import CONTROL_PERIOD_S, NominalArm, actuator_ids, substeps
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.identify import identify_outer_loop, plant_hash
from testbed.design.regimes import (
    cover_summary,
    hold_below,
    run_design,
    say,
    write_manifest,
)
from testbed.design.stored import DesignContext, save_design
from testbed.design.torque.designs import TORQUE_DESIGNS, synthesize_torque_design
from testbed.design.torque.identify import collect_torque_data
from testbed.design.torque.plants import FeedbackResidual, feedback_residual
from testbed.design.uncertainty import (
    COVER_ORDER,
    FAMILY_TIMES,
    PlantFamily,
    barrier_linearization,
    plant_family,
    to_continuous,
)
from testbed.runner import simulate
from testbed.runner.plant import make_plant, nominal_arm_model
from testbed.scenarios import Scenario, Uncertainty
from testbed.scenarios.regime import regime_name
from testbed.scenarios.registry import FREE_INTRUSION_M

#: PRBS amplitude on the acceleration command [rad/s^2] during identification.
ACCEL_AMPLITUDE = 5.0
#: Finite-difference step of the nominal law's derivative [rad, rad/s].
FD_STEP = 1e-6
#: File name of the identified a -> q model (joint units, rad/s^2 -> rad) in the regime's folder,
#: the prediction model of the torque-level MPC (same layout as the velocity level's
#: ``outer_loop.model.npz``: x = [3 velocity modes; q], 1 ms).


def _law(arm: NominalArm, q: Array, qdot: Array, accel: Array) -> Array:
    mass, bias = arm.dynamics(q, qdot)
    return mass @ accel + bias


def linearize_inverse_dynamics(scenario: Scenario, t: float, *, mass_scale: Array | None = None,
                               inertia_scale: Array | None = None,
                               transform: Array | None = None,
                               friction: bool = True) -> ct.StateSpace:
    """MuJoCo's linearization of u -> q through tau = M0(q)(qddot_d + T u) + c0 at reference t.

    Over one control period tau is held: x+ = A_T x + B_T tau (``mjd_transitionFD`` of the
    perturbed arm, composed over the substeps), and the nominal law linearized at the
    reference, delta tau = M0 T delta u + T_x delta x, gives
    x+ = (A_T + B_T T_x) x + B_T M0 T u (T = I when ``transform`` is None). ``friction=False``
    drops MuJoCo's Coulomb friction (``frictionloss``) from the linearization: where a joint's
    velocity crosses zero its constraint enters as a stiff damper (the cover is of the masses;
    the friction is in the identified model).
    """
    realization = scenario.realize(0)
    if mass_scale is not None:
        realization = dataclasses.replace(realization, mass_scale=np.asarray(mass_scale))
    if inertia_scale is not None:
        realization = dataclasses.replace(realization, inertia_scale=np.asarray(inertia_scale))
    model = make_plant(scenario, realization, "torque")
    if not friction:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    data = mujoco.MjData(model)
    arm = NominalArm(nominal_arm_model(scenario))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, max(t + 0.01, 0.01))
    k = int(round(t / CONTROL_PERIOD_S))
    q, qdot, qdd = traj.q[k], traj.qdot[k], traj.qddot[k]
    acts = actuator_ids(model, "torque")
    data.qpos[:], data.qvel[:] = q, qdot
    data.ctrl[acts] = _law(arm, q, qdot, qdd)
    mujoco.mj_forward(model, data)
    a = np.zeros((6, 6))
    b = np.zeros((6, model.nu))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, a, b, None, None)
    b = b[:, acts]
    a_t, b_t = np.eye(6), np.zeros((6, 3))
    for _ in range(substeps(model)):
        a_t, b_t = a @ a_t, a @ b_t + b
    t_x = np.zeros((3, 6))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = FD_STEP
        up = _law(arm, q + dx[:3], qdot + dx[3:], qdd)
        down = _law(arm, q - dx[:3], qdot - dx[3:], qdd)
        t_x[:, j] = (up - down) / (2 * FD_STEP)
    c = np.hstack([np.eye(3), np.zeros((3, 3))])
    gain = np.eye(3) if transform is None else np.asarray(transform, dtype=float)
    return ct.ss(a_t + b_t @ t_x, b_t @ arm.mass_matrix(q) @ gain, c, np.zeros((3, 3)),
                 CONTROL_PERIOD_S)


def input_transform(scenario: Scenario) -> Array:
    """T = Mbar^-1/2, Mbar the nominal inertia matrix averaged over the cover's reference times."""
    arm = NominalArm(nominal_arm_model(scenario))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, max(FAMILY_TIMES) + 0.01)
    mean = np.mean([arm.mass_matrix(traj.q[int(round(t / CONTROL_PERIOD_S))])
                    for t in FAMILY_TIMES], axis=0)
    vals, vecs = np.linalg.eigh(mean)
    return np.asarray(vecs @ np.diag(vals**-0.5) @ vecs.T, dtype=float)


def identify_acceleration_plant(scenario: Scenario) -> ct.StateSpace:
    """N4SID model a -> q (3 slow modes from damping and friction + 3 integrators)."""
    return identify_outer_loop(collect_torque_data(scenario, amplitude=ACCEL_AMPLITUDE,
                                                   at="acceleration"))


@dataclasses.dataclass(frozen=True)
class TorqueCover:
    """The torque level's two-part cover of the +-20 % family and the family it covers.

    Attributes
    ----------
    cover : UcoverResult
        W_I, fitted from the split up and held below it.
    residual : FeedbackResidual
        Delta_k below the split.
    family : PlantFamily
        MuJoCo's linearizations on the grid from the lap frequency to 1000 rad/s.

    """

    cover: UcoverResult
    residual: FeedbackResidual
    family: PlantFamily


def torque_cover(scenario: Scenario, plant_d: ct.StateSpace, transform: Array) -> TorqueCover:
    """Cover the family of ``scenario`` around the identified u -> q model ``plant_d``.

    The family is MuJoCo's linearization from the lap frequency 2 pi / period_s to 1000 rad/s.
    Its cover has two parts (:mod:`testbed.design.torque.plants`): the input multiplicative
    W_I, fitted from :data:`~testbed.design.torque.plants.MASS_COVER_FROM` up, where the
    relative error is the mass error, and held at its value there below
    (:func:`~testbed.design.regimes.hold_below`); and below it the feedback residual
    Delta_k, the frozen stiffness of the perturbed arm (:func:`feedback_residual`).
    """
    grid = np.logspace(np.log10(2 * np.pi / scenario.path.period_s), 3, 50)
    family = plant_family(plant_d, scenario, grid, spread=scenario.uncertainty.spread,
                          linearize=functools.partial(linearize_inverse_dynamics,
                                                      transform=transform, friction=False))
    residual = feedback_residual(family.omega, family.nominal, family.responses)
    split = len(residual.omega)
    mass = dataclasses.replace(
        family, omega=family.omega[split:], responses=family.responses[:, split:],
        nominal=family.nominal[split:], rel_error=family.rel_error[:, split:])
    low = np.logspace(-3, np.log10(mass.omega[0]), 20, endpoint=False)
    omega, nominal, responses = hold_below(mass, plant_d, low)
    cover = ucover(nominal, responses, omega, order=COVER_ORDER, side="input")
    return TorqueCover(cover=cover, residual=residual, family=family)


def prepare_torque(scenario: Scenario) -> tuple[DesignContext, Array, FeedbackResidual]:
    """Identify u -> q, cover the +-20 % family (:func:`torque_cover`), linearize the barrier.

    Returns the design context, the input transform T and Delta_k.
    """
    transform = input_transform(scenario)
    accel = identify_acceleration_plant(scenario)
    plant_d = ct.ss(accel.A, accel.B @ transform, accel.C, accel.D, accel.dt)
    covered = torque_cover(scenario, plant_d, transform)
    ctx = DesignContext(scenario=scenario, plant_discrete=plant_d, plant=to_continuous(plant_d),
                        cover=covered.cover, barrier=barrier_linearization(scenario),
                        plant_hash=plant_hash(plant_d))
    return ctx, transform, covered.residual


def synthesize_torque(scenario: Scenario, names: Sequence[str] | None = None,
                      directory: str | Path | None = None, verbose: bool = True
                      ) -> dict[str, float]:
    """Synthesize and store the torque-level designs of ``scenario``'s regime; timings [s]."""
    from controllers.registry import SYNTHESIZED_DIR

    regime = regime_name(scenario)
    out = Path(directory) if directory is not None else regime_dir(SYNTHESIZED_DIR, regime)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    say(verbose, f"regime {regime}: identifying a -> q through the nominal inverse dynamics ...")
    ctx, transform, residual = prepare_torque(scenario)
    plant_d = ctx.plant_discrete
    save_prediction_model(ct.ss(plant_d.A, plant_d.B @ np.linalg.inv(transform), plant_d.C,
                                plant_d.D, plant_d.dt), out / ACCELERATION_MODEL_FILE)
    timings["prepare"] = time.perf_counter() - start
    results: dict[str, dict[str, Any]] = {}
    for name in tuple(names or TORQUE_DESIGNS):
        t0 = time.perf_counter()
        results[name] = run_design(functools.partial(
            _synthesize_and_save, name, ctx, transform, residual, out, verbose), name, verbose)
        timings[name] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    write_manifest(out, regime, scenario, results, timings, cover=cover_summary(
        ctx, plant="a -> q through tau = M0(q) (qddot_d + a) + c0(q, qdot)"))
    return timings


def _synthesize_and_save(name: str, ctx: DesignContext, transform: Array,
                         residual: FeedbackResidual, out: Path, verbose: bool) -> list[Path]:
    """Synthesize ``name``; store it if its peak is below 1 and MuJoCo's closed loop holds.

    The closed loop: nominal masses, the regime's scenario with the obstacle out of reach, the
    whole run. A stored torque design is picked up by ``paper_torque`` runs as the regime's
    own, so one that misses its specification or fails in MuJoCo is not stored.
    """
    design = synthesize_torque_design(name, ctx, transform, residual, verbose=verbose)
    peak = float(design.synthesis["mu_peak"])
    if not peak < 1.0:
        raise SynthesisError(f"{name}: peak {peak:.4g} >= 1 at the torque level, not stored "
                             "(docs/regimes.md)")
    check = dataclasses.replace(
        ctx.scenario, name=f"{ctx.scenario.name}_check", uncertainty=Uncertainty(mode="none"),
        obstacle=dataclasses.replace(ctx.scenario.obstacle, intrusion_m=FREE_INTRUSION_M))
    run = simulate(check, lti_controller(design.spec), 0)
    if run.diverged:
        raise SynthesisError(f"{name}: peak {peak:.4g}, but the nominal closed loop in MuJoCo "
                             f"({check.name}) failed: {run.failure}; not stored")
    return save_design(design, out)
