"""The outer-loop plant from data: velocity command u to joint angle q, through the servo.

Identification (paper Sec. III-C) runs the nominal MuJoCo arm along the reference with a PRBS
added to the feedforward velocity command, u = qdot_d + e, servo closed, and identifies by
N4SID (the ``nfoursid`` package, PO-MOESP) a discrete model at the 1 ms control period.

Grey box, and why: the plant contains three exact integrators (q is the integral of qdot). A
black-box N4SID on (u, q) estimates them as poles near, not at, z = 1, which wrecks the model
below ~1 rad/s (measured: 100 % error at 0.1 rad/s). We therefore identify the stable map from
u_k to the position increment over one period, d_k = (q_{k+1} - q_k)/dt (order 3: the servo
modes), and append the integrators exactly:

    x_{k+1} = A x_k + B u_k,   d_k = C x_k + D u_k,   q_{k+1} = q_k + dt d_k.

This is exact in discrete time (no sampled-velocity approximation). The result is
cross-checked against MuJoCo's own linearization, :func:`linearize_outer_loop`
(``mjd_transitionFD``, composed over the physics substeps of one period).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import control
import mujoco
import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.robust.errors import SynthesisError
from testbed.arm.model import CONTROL_PERIOD_S, actuator_ids, substeps
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.runner import simulate
from testbed.runner.log import RunResult
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS, Scenario

#: PRBS amplitude on the velocity command [rad/s]: small against the servo's torque limits.
DEFAULT_AMPLITUDE = 0.05
#: PRBS hold time [control periods]: 5 ms, a flat spectrum up to ~400 rad/s.
DEFAULT_HOLD = 5
#: Identification window on the reference [s]: after the ramp, across the obstacle arc.
DEFAULT_WINDOW = (1.0, 4.0)
#: N4SID block rows (past/future horizon).
DEFAULT_BLOCK_ROWS = 8
#: Order of the stable increment model (the three servo modes).
SERVO_ORDER = 3


def prbs(n: int, hold: int, amplitude: float, seed: int) -> Array:
    """Pseudo-random binary sequence on 3 channels, held ``hold`` samples, shape (n, 3)."""
    rng = np.random.default_rng(seed)
    levels = np.sign(rng.standard_normal((n // hold + 1, 3)))
    levels[levels == 0] = 1.0
    return amplitude * np.repeat(levels, hold, axis=0)[:n]


class Excitation(Controller):
    """Open position loop for identification: u = qdot_d + e[k] (servo closed)."""

    name = "excitation"
    command_level = "velocity"

    def __init__(self, signal: Array) -> None:
        self.signal = np.asarray(signal, dtype=float)

    def reset(self, context: ControllerContext) -> None:
        """Check the signal covers the run."""
        if len(self.signal) < len(context.reference.t) - 1:
            raise SynthesisError(
                f"excitation has {len(self.signal)} samples, the run needs "
                f"{len(context.reference.t) - 1}"
            )

    def step(self, obs: Observation) -> Array:
        """Feedforward plus excitation [rad/s]."""
        return obs.qdot_d + self.signal[obs.k]


@dataclass(frozen=True)
class IdentificationData:
    """Deviations from the reference over the identification window.

    Attributes
    ----------
    t : (N,) [s]; du : (N, 3) the excitation, command minus the unexcited run's [rad/s];
    increment : (N, 3) (dq_{k+1} - dq_k)/dt, dq = q minus the unexcited run's q [rad/s].

    """

    t: Array
    du: Array
    increment: Array


def identification_scenario(scenario: Scenario) -> Scenario:
    """What is identified for ``scenario``'s regime: ``nominal`` with its actuation and path.

    The servo gains, the command level and the lap time are the regime's (docs/regimes.md);
    masses, disturbance and noise stay nominal, as in Sec. III-C.
    """
    return dataclasses.replace(SCENARIOS.get("nominal"), actuation=scenario.actuation,
                               path=scenario.path)


#: The exciting controller of :func:`excitation_runs` (its own type comes back).
LawT = TypeVar("LawT", bound=Controller)


def excitation_runs(base: Scenario, window: tuple[float, float],
                    make_law: Callable[[Array], LawT], *, amplitude: float, hold: int,
                    seed: int, what: str) -> tuple[Array, LawT, RunResult, RunResult]:
    """The PRBS excitation run on ``base`` up to the window's end, and its zero-signal twin.

    Parameters
    ----------
    base : Scenario
        The plant to excite (cut to ``window[1] + 0.01`` s).
    window : (float, float)
        The identification window [s].
    make_law : callable
        Signal (N, 3) -> the exciting controller.
    amplitude, hold, seed
        Of :func:`prbs` (and the runs' seed).
    what : str
        Named in the error of a diverged run.

    Returns
    -------
    signal, law, excited, baseline
        The PRBS, the excited run's controller, and both runs.

    Raises
    ------
    SynthesisError
        If either run diverged.

    """
    run_s = window[1] + 0.01
    run = dataclasses.replace(base, duration_s=run_s, settle_window_s=(0.0, run_s))
    signal = prbs(int(round(run_s / CONTROL_PERIOD_S)), hold, amplitude, seed)
    law = make_law(signal)
    excited = simulate(run, law, seed=seed)
    baseline = simulate(run, make_law(np.zeros_like(signal)), seed=seed)
    for result in (excited, baseline):
        if result.diverged:
            raise SynthesisError(f"{what} run diverged: {result.failure}")
    return signal, law, excited, baseline


def collect_data(
    scenario: Scenario | None = None,
    *,
    window: tuple[float, float] = DEFAULT_WINDOW,
    amplitude: float = DEFAULT_AMPLITUDE,
    hold: int = DEFAULT_HOLD,
    seed: int = 0,
) -> IdentificationData:
    """Run the excitation on the (nominal) plant and cut the identification window."""
    base = scenario or SCENARIOS.get("nominal")
    _, _, excited, baseline = excitation_runs(base, window, Excitation, amplitude=amplitude,
                                              hold=hold, seed=seed, what="identification")
    # The baseline removes what the reference itself does to q (servo lag under the
    # reference acceleration), which is not explained by the excitation and biases N4SID.
    dq = excited.log.q - baseline.log.q
    dt = CONTROL_PERIOD_S
    k0, k1 = int(round(window[0] / dt)), int(round(window[1] / dt))
    return IdentificationData(
        t=excited.log.t[k0:k1],
        du=excited.log.u[k0:k1] - baseline.log.u[k0:k1],
        increment=(dq[k0 + 1 : k1 + 1] - dq[k0:k1]) / dt,
    )


def identify_outer_loop(
    data: IdentificationData | None = None, *, block_rows: int = DEFAULT_BLOCK_ROWS
) -> control.StateSpace:
    """N4SID model u -> q at the control period (order 6: 3 servo modes + 3 integrators)."""
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    data = data or collect_data()
    cols_u, cols_y = ["u1", "u2", "u3"], ["d1", "d2", "d3"]
    frame = pd.DataFrame(np.hstack([data.du, data.increment]), columns=cols_u + cols_y)
    n4sid = NFourSID(frame, output_columns=cols_y, input_columns=cols_u,
                     num_block_rows=block_rows)
    n4sid.subspace_identification()
    model, _ = n4sid.system_identification(rank=SERVO_ORDER)
    a, b, c, d = (np.asarray(m, dtype=float) for m in (model.a, model.b, model.c, model.d))
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
        raise SynthesisError(
            f"identified servo modes are unstable: |eig| = {np.abs(np.linalg.eigvals(a))}"
        )
    dt = CONTROL_PERIOD_S
    a_full = np.block([[a, np.zeros((3, 3))], [dt * c, np.eye(3)]])
    b_full = np.vstack([b, dt * d])
    c_full = np.hstack([np.zeros((3, SERVO_ORDER)), np.eye(3)])
    return control.ss(a_full, b_full, c_full, np.zeros((3, 3)), dt)


def linearize_outer_loop(
    scenario: Scenario | None = None,
    t: float = 2.5,
    *,
    mass_scale: Array | None = None,
    inertia_scale: Array | None = None,
    q: Array | None = None,
) -> control.StateSpace:
    """MuJoCo's linearization of u -> q over one control period at the reference point t.

    u is the command of the scenario's level (``actuation.level``): the servos' velocity
    command, or at the torque level the motors' torque, set to the reference's inverse
    dynamics (the operating point).

    ``mjd_transitionFD`` (centred differences) gives one physics step x+ = A x + B u with
    x = [q; qdot]; the control period holds u over ``substeps`` steps, so
    A_T = A^n, B_T = (A^(n-1) + ... + I) B. Optional mass/inertia factors linearize a
    perturbed plant (for the uncertainty cover); ``q`` overrides the configuration.
    """
    base = scenario or SCENARIOS.get("nominal")
    realization = base.realize(0)
    if mass_scale is not None:
        realization = dataclasses.replace(realization, mass_scale=np.asarray(mass_scale))
    if inertia_scale is not None:
        realization = dataclasses.replace(realization, inertia_scale=np.asarray(inertia_scale))
    level = base.actuation.level
    model = make_plant(base, realization, level)
    data = mujoco.MjData(model)
    traj = sample_trajectory(base.path, CONTROL_PERIOD_S, max(t + 0.01, 0.01))
    k = int(round(t / CONTROL_PERIOD_S))
    data.qpos[:] = traj.q[k] if q is None else q
    data.qvel[:] = traj.qdot[k]
    acts = actuator_ids(model, level)
    if level == "velocity":
        data.ctrl[acts] = traj.qdot[k]
    else:  # the torque that holds the reference's acceleration (inverse dynamics)
        data.qacc[:] = traj.qddot[k]
        mujoco.mj_inverse(model, data)
        data.ctrl[acts] = data.qfrc_inverse
    mujoco.mj_forward(model, data)
    nx = 2 * model.nv
    a = np.zeros((nx, nx))
    b = np.zeros((nx, model.nu))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, a, b, None, None)
    b = b[:, acts]
    a_t, b_t = np.eye(nx), np.zeros((nx, 3))
    for _ in range(substeps(model)):
        a_t, b_t = a @ a_t, a @ b_t + b
    c = np.hstack([np.eye(3), np.zeros((3, 3))])
    return control.ss(a_t, b_t, c, np.zeros((3, 3)), CONTROL_PERIOD_S)


def plant_hash(sys: control.StateSpace) -> str:
    """SHA-256 of a state-space realization (A, B, C, D, dt), for controller sidecars."""
    digest = hashlib.sha256()
    for mat in (sys.A, sys.B, sys.C, sys.D):
        digest.update(np.ascontiguousarray(mat, dtype=float).tobytes())
    digest.update(np.float64(sys.dt or 0.0).tobytes())
    return "sha256:" + digest.hexdigest()
