"""Torque-level synthesis: the designs on the arm linearized by its nominal inverse dynamics.

The design plant is a -> q with tau = M0(q) (qddot_d + a) + c0(q, qdot)
(:mod:`controllers.torque_outer`: why not tau -> q directly). Its pipeline mirrors the velocity
level's (:mod:`testbed.design.designs`):

- identification: the nominal arm under that law, with a PD on the error (10 rad/s) to keep
  it on the path and a PRBS on the acceleration command, N4SID on the command deviation ->
  the position increment, integrators appended exactly (the grey box of
  :func:`testbed.design.identify.identify_outer_loop`); friction is in the data;
- cover: MuJoCo's linearization at the mass/inertia corners and interior samples
  (:func:`linearize_inverse_dynamics`: ``mjd_transitionFD`` of the perturbed arm composed
  with the nominal law's own derivative), held below the grid as the velocity regimes'
  (:func:`testbed.design.regime_synthesis.hold_below`); Delta_p is now sized by the masses;
- designs: ``hinf``, ``mu``, ``dsa_mu`` (``dsa_mu_task`` too when asked) with the default
  weights, stored with ``feedforward = "reference_acceleration"`` and ``command_level =
  "torque"`` if their peak is below 1 (none is: the cover exceeds 1, docs/regimes.md).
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

from controllers.regime_store import regime_dir
from controllers.robust.errors import SynthesisError
from controllers.robust.ucover import ucover
from controllers.torque_outer import REFERENCE_ACCELERATION
from testbed.arm.model import CONTROL_PERIOD_S, NominalArm, actuator_ids, substeps
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.designs import (
    COVER_GRID,
    COVER_ORDER,
    DesignContext,
    save_design,
    synthesize,
)
from testbed.design.identify import identify_outer_loop, plant_hash
from testbed.design.regime_files import (
    LOW_GRID,
    cover_summary,
    hold_below,
    run_design,
    say,
    write_manifest,
)
from testbed.design.torque_identify import collect_torque_data
from testbed.design.uncertainty import barrier_linearization, plant_family, to_continuous
from testbed.runner.plant import make_plant, nominal_arm_model
from testbed.scenarios import Scenario
from testbed.scenarios.regime import regime_name

#: The torque-level designs (no ``dsa_mu_literal``; ``dsa_mu_task`` on request).
TORQUE_DESIGNS: tuple[str, ...] = ("hinf", "mu", "dsa_mu")
#: PRBS amplitude on the acceleration command [rad/s^2] during identification.
ACCEL_AMPLITUDE = 5.0
#: Finite-difference step of the nominal law's derivative [rad, rad/s].
FD_STEP = 1e-6


def _law(arm: NominalArm, q: Array, qdot: Array, accel: Array) -> Array:
    mass, bias = arm.dynamics(q, qdot)
    return mass @ accel + bias


def linearize_inverse_dynamics(scenario: Scenario, t: float, *, mass_scale: Array | None = None,
                               inertia_scale: Array | None = None) -> ct.StateSpace:
    """MuJoCo's linearization of a -> q through tau = M0(q)(qddot_d + a) + c0 at reference t.

    Over one control period tau is held: x+ = A_T x + B_T tau (``mjd_transitionFD`` of the
    perturbed arm, composed over the substeps), and the nominal law linearized at the
    reference, delta tau = M0 delta a + T_x delta x, gives x+ = (A_T + B_T T_x) x + B_T M0 a.
    """
    realization = scenario.realize(0)
    if mass_scale is not None:
        realization = dataclasses.replace(realization, mass_scale=np.asarray(mass_scale))
    if inertia_scale is not None:
        realization = dataclasses.replace(realization, inertia_scale=np.asarray(inertia_scale))
    model = make_plant(scenario, realization, "torque")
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
    return ct.ss(a_t + b_t @ t_x, b_t @ arm.mass_matrix(q), c, np.zeros((3, 3)),
                 CONTROL_PERIOD_S)


def identify_acceleration_plant(scenario: Scenario) -> ct.StateSpace:
    """N4SID model a -> q (3 slow modes from damping and friction + 3 integrators)."""
    return identify_outer_loop(collect_torque_data(scenario, amplitude=ACCEL_AMPLITUDE,
                                                   at="acceleration"))


def prepare_torque(scenario: Scenario) -> DesignContext:
    """Identify a -> q, cover the +-20 % family (held below the grid), linearize the barrier."""
    plant_d = identify_acceleration_plant(scenario)
    family = plant_family(plant_d, scenario, COVER_GRID, spread=scenario.uncertainty.spread,
                          linearize=linearize_inverse_dynamics)
    omega, nominal, responses = hold_below(family, plant_d, LOW_GRID)
    cover = ucover(nominal, responses, omega, order=COVER_ORDER, side="input")
    return DesignContext(scenario=scenario, plant_discrete=plant_d,
                         plant=to_continuous(plant_d), cover=cover,
                         barrier=barrier_linearization(scenario), plant_hash=plant_hash(plant_d))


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
    ctx = prepare_torque(scenario)
    timings["prepare"] = time.perf_counter() - start
    results: dict[str, dict[str, Any]] = {}
    for name in tuple(names or TORQUE_DESIGNS):
        t0 = time.perf_counter()
        results[name] = run_design(functools.partial(
            _synthesize_and_save, name, ctx, out, verbose), name, verbose)
        timings[name] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    write_manifest(out, regime, scenario, results, timings, cover=cover_summary(
        ctx, plant="a -> q through tau = M0(q) (qddot_d + a) + c0(q, qdot)"))
    return timings


def _synthesize_and_save(name: str, ctx: DesignContext, out: Path, verbose: bool) -> list[Path]:
    """Synthesize ``name``; store it only if its peak (gamma or mu) is below 1.

    A torque design that misses its own specification is not stored: ``hinf`` at gamma 2.40
    diverged in MuJoCo (RMSE 100 mm), so a stored one would be picked up by ``paper_torque``
    runs as the regime's own design.
    """
    design = synthesize(name, ctx, None, verbose)
    peak = float(design.synthesis["mu_peak"])
    if not peak < 1.0:
        raise SynthesisError(f"{name}: peak {peak:.4g} >= 1 at the torque level, not stored "
                             "(docs/regimes.md)")
    return save_design(_at_torque(design), out)


def _at_torque(design: Any) -> Any:
    """The design's spec as a torque-level acceleration design (runs via InverseDynamics)."""
    meta = dict(design.spec.metadata)
    meta["synthesis"] = {**meta.get("synthesis", {}), "output": (
        "joint acceleration a [rad/s^2]; tau = M0(q) a + c0(q, qdot) "
        "(controllers/torque_outer.py)")}
    design.spec = dataclasses.replace(design.spec, command_level="torque",
                                      feedforward=REFERENCE_ACCELERATION, metadata=meta)
    return design
