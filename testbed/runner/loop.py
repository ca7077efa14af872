"""The one closed loop: N plants in a MuJoCo batch, N controllers as one policy, in lockstep.

Each control period k: the true states [q; qdot] are logged, the scenario's sensor noise is
added (the measured states), the policy returns the N commands, the commands and the
disturbance torque are written, and the batch advances every plant by the physics substeps of
one period (``Batch.rollout``, in C with the GIL released), recording the actuator torque of
the first substep. :func:`testbed.runner.simulate` is this loop with N = 1 and the controller
itself as the policy; :func:`testbed.runner.run_batch` is it with N seeds.

Divergence ends a run early and is recorded, never raised: a MuJoCo warning (bad ctrl, qacc,
qvel or qpos) stops that plant at once and the run keeps the steps before it, with the true
time; a non-finite state, a joint speed above :data:`RUNAWAY_SPEED` or a non-finite command is
checked every :data:`CHECK_EVERY` steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from controllers.base import ControllerContext
from controllers.batched import BatchPolicy
from testbed.arm.kinematics import Barrier
from testbed.arm.model import CONTROL_PERIOD_S, JOINTS, NominalArm, actuator_ids, substeps
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.errors import ModelError
from testbed.runner.log import RunLog, RunResult
from testbed.runner.metrics import finish_run
from testbed.runner.plant import batch_plant
from testbed.scenarios import Realization, Scenario

#: Joint speed beyond which the run counts as diverged [rad/s].
RUNAWAY_SPEED = 50.0
#: Steps between the state and command checks.
CHECK_EVERY = 10
#: MuJoCo warnings that end a run.
BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
#: Control steps of sensor noise drawn per run at a time (bounds the noise buffer's memory).
_NOISE_BLOCK = 1000
#: ``frame_callback(model, data, k)``: called after every control step of a single run.
FrameCallback = Callable[[mujoco.MjModel, mujoco.MjData, int], None]


def make_contexts(scenario: Scenario, realizations: Sequence[Realization],
                  traj: JointTrajectory, model: mujoco.MjModel) -> list[ControllerContext]:
    """What each run's controller may know: nominal arm, reference, believed obstacle, limits.

    Parameters
    ----------
    scenario : Scenario
        The experiment (obstacle size, torque limits).
    realizations : sequence of Realization
        One per run; only the *believed* obstacle centre is passed on.
    traj : JointTrajectory
        The reference (shared).
    model : mujoco.MjModel
        A plant of the scenario, for the servo command range [rad/s].

    """
    nominal = NominalArm()  # shared: its methods copy what they return
    velocity = np.array([model.actuator(j).ctrlrange[1] for j in JOINTS])
    return [
        ControllerContext(
            dt=CONTROL_PERIOD_S, reference=traj, nominal=nominal,
            barrier=Barrier(centre=(float(r.obstacle_belief[0]), float(r.obstacle_belief[1])),
                            radius=scenario.obstacle.radius,
                            safety_distance=scenario.obstacle.safety_distance),
            torque_limits=np.array(scenario.actuation.torque_limits), velocity_limits=velocity,
        )
        for r in realizations
    ]


class Lockstep:
    """One lockstep run of a policy over N realizations (build it, then :meth:`run`).

    Parameters
    ----------
    scenario : Scenario
        The experiment.
    policy : BatchPolicy
        The N controllers (reset here).
    realizations : sequence of Realization
        One per run, in result order.
    traj : JointTrajectory
        The reference on the 1 kHz grid.
    nthread : int
        Physics threads (0: every CPU).
    keep_logs : bool
        Keep each run's per-step log in its result (else only the metrics).
    frame_callback : callable, optional
        ``frame_callback(model, data, k)`` after every control step; N must be 1.

    """

    def __init__(self, scenario: Scenario, policy: BatchPolicy,
                 realizations: Sequence[Realization], traj: JointTrajectory, *,
                 nthread: int = 0, keep_logs: bool = True,
                 frame_callback: FrameCallback | None = None) -> None:
        self.scenario, self.policy, self.traj = scenario, policy, traj
        self.realizations, self.keep_logs = list(realizations), keep_logs
        nsim = len(self.realizations)
        if frame_callback is not None and nsim != 1:
            raise ModelError(f"a frame callback follows one run, got {nsim}")
        self.frame_callback = frame_callback
        base, self.batch = batch_plant(scenario, self.realizations, policy.command_level, nthread)
        acts = actuator_ids(base, policy.command_level)
        if acts != list(range(acts[0], acts[0] + 3)):
            raise ModelError(f"actuators of one level must be contiguous, got ids {acts}")
        policy.reset(make_contexts(scenario, self.realizations, traj, base))
        self.command = self.batch.bind("ctrl")[:, acts[0] : acts[0] + 3]
        self.n, self.n_sub = len(traj.t) - 1, substeps(base)
        self._schedule()
        self._buffers(nsim)

    def _schedule(self) -> None:
        """The disturbance torque per step and the steps it switches on and off."""
        self.tau_d = self.scenario.disturbance.torque(self.traj.t[: self.n])
        on = np.flatnonzero(np.any(self.tau_d != 0, axis=1))
        self.k_on, self.k_off = (int(on[0]), int(on[-1]) + 1) if on.size else (self.n, self.n)
        self.noisy = bool(np.any(self.scenario.noise.std > 0))

    def _buffers(self, nsim: int) -> None:
        n = self.n
        self.state = np.empty((n, nsim, 6))  # true [q; qdot] at each control instant
        self.meas = np.empty((n, nsim, 6)) if self.noisy and self.keep_logs else None
        self.meas_row = np.empty((nsim, 6))
        self.u, self.tau, self.cpu = np.empty((n, nsim, 3)), np.empty((n, nsim, 3)), \
            np.empty((n, nsim))
        self.noise = np.empty((0, nsim, 6))
        self.active = np.ones(nsim, dtype=bool)
        self.ids: NDArray[np.int32] | None = None  # the active runs, None while all are
        self.record = {"qfrc_actuator": np.empty((nsim, self.n_sub, 3))}
        self.k_run = np.full(nsim, n)
        self.failures: list[str | None] = [None] * nsim

    def run(self) -> list[RunResult]:
        """Step every run to the end (or its failure); one result per realization."""
        batch, traj = self.batch, self.traj
        qpos, qvel = self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        qfrc_applied, policy, clock = batch.bind("qfrc_applied"), self.policy, time.perf_counter
        batch.reset()
        qpos[:] = traj.q[0]
        qvel[:] = traj.qdot[0]
        batch.forward()
        self.warned = batch.warning[:, :, 1].copy()  # (run, warning, [lastinfo, number])
        self.n_active = len(self.realizations)
        with np.errstate(all="ignore"):  # diverging runs are detected, not warned about
            for k in range(self.n):
                row = self.state[k]
                row[:, :3] = qpos
                row[:, 3:] = qvel
                meas = self._measure(k, row) if self.noisy else row
                start = clock()
                u = policy.step(k, meas)
                elapsed = clock() - start
                self.cpu[k] = policy.cpu_s if policy.cpu_s is not None else elapsed / self.n_active
                self.u[k] = u
                self.command[:] = u
                if self.k_on <= k < self.k_off:
                    qfrc_applied[:] = self.tau_d[k]
                elif k == self.k_off:
                    qfrc_applied[:] = 0.0
                self._advance(k)
                if k % CHECK_EVERY == CHECK_EVERY - 1 or k == self.n - 1:
                    self._check(k)
                if not self.n_active:
                    break
        return self._results()

    def _measure(self, k: int, row: Array) -> Array:
        """The measured states of step k: true state plus each run's own noise stream."""
        j = k % _NOISE_BLOCK
        if j == 0:
            m = min(_NOISE_BLOCK, self.n - k)
            self.noise = np.stack(
                [self.scenario.noise.sample(r.noise_rng, m) for r in self.realizations], axis=1
            )
        meas = self.meas[k] if self.meas is not None else self.meas_row
        np.add(row, self.noise[j], out=meas)
        return meas

    def _advance(self, k: int) -> None:
        """One control period of physics for the active runs; the torque of its first substep."""
        ids = self.ids
        try:
            self.batch.rollout(self.n_sub, record=("qfrc_actuator",), ids=ids, out=self.record)
        except mujoco.batch.SimulationError as exc:
            self._stop_warned(k, [int(i) for i in exc.ids])
        first = self.record["qfrc_actuator"][:, 0]
        if ids is None:
            self.tau[k] = first
        else:
            self.tau[k, ids] = first
        if self.frame_callback is not None and self.active[0]:
            data = self.batch.get_data(0, getattr(self, "_frame_data", None))
            self._frame_data = data
            model = self.batch.get_model(0)
            mujoco.mj_forward(model, data)
            self.frame_callback(model, data, k)

    def _stop_warned(self, k: int, runs: Sequence[int]) -> None:
        """End the runs whose MuJoCo warning counters rose during step k (kept: steps < k)."""
        counts, times = self.batch.warning[:, :, 1], self.batch.bind("time")
        for i in runs:
            rose = np.flatnonzero(counts[i] > self.warned[i])
            name = mujoco.mjtWarning(int(rose[0])).name if rose.size else "warning"
            self.failures[i] = f"MuJoCo warning {name} at t = {float(times[i]):.3f} s"
            self.k_run[i] = k
        self._deactivate(runs)

    def _deactivate(self, runs: Sequence[int]) -> None:
        self.active[list(runs)] = False
        ids = np.flatnonzero(self.active).astype(np.int32)
        self.ids, self.n_active = ids, int(ids.size)
        self.record = {"qfrc_actuator": np.empty((int(ids.size), self.n_sub, 3))}

    def _check(self, k: int) -> None:
        """End the runs with a non-finite state or command, or a runaway joint, after step k.

        Cheap on the healthy path (it runs every ``CHECK_EVERY`` steps): a few whole-array
        reductions; the reasons are worked out only for the runs that fail.
        """
        ids = self.ids
        qpos, qvel = (self._qpos, self._qvel) if ids is None else (self._qpos[ids],
                                                                   self._qvel[ids])
        window = self.u[k - (k % CHECK_EVERY) : k + 1]
        u_ok = np.isfinite(window if ids is None else window[:, ids]).all(axis=(0, 2))
        speed = np.abs(qvel).max(axis=1)
        bad = ~(speed <= RUNAWAY_SPEED) | ~np.isfinite(qpos).all(axis=1) | ~u_ok  # NaN: bad
        if not bad.any():
            return
        idx = np.flatnonzero(self.active) if ids is None else ids
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        times = self.batch.bind("time")
        for j in np.flatnonzero(bad):
            i, t = int(idx[j]), float(times[idx[j]])
            if not finite[j]:
                self.failures[i] = f"non-finite state at t = {t:.3f} s"
            elif speed[j] > RUNAWAY_SPEED:
                self.failures[i] = (f"runaway joint speed {speed[j]:.1f} rad/s > "
                                    f"{RUNAWAY_SPEED} at t = {t:.3f} s")
            else:
                t_k = k * CONTROL_PERIOD_S
                self.failures[i] = f"controller returned a non-finite command near t = {t_k:.3f} s"
            self.k_run[i] = k + 1
        self._deactivate(idx[bad].tolist())

    def _results(self) -> list[RunResult]:
        policy, results = self.policy, []
        for i, real in enumerate(self.realizations):
            kr = int(self.k_run[i])
            run_state = np.ascontiguousarray(self.state[:kr, i])  # the (N, 6) layout of a run
            measured = run_state if self.meas is None else np.ascontiguousarray(self.meas[:kr, i])
            result = finish_run(
                self.scenario, policy.name, policy.command_level, real.seed, real, self.traj,
                state=run_state, measured=measured, u=np.ascontiguousarray(self.u[:kr, i]),
                tau=np.ascontiguousarray(self.tau[:kr, i]),
                cpu=np.ascontiguousarray(self.cpu[:kr, i]), failure=self.failures[i],
            )
            if not self.keep_logs:
                result.log = EMPTY_LOG
            results.append(result)
        return results


def lockstep(scenario: Scenario, policy: BatchPolicy, realizations: Sequence[Realization],
             traj: JointTrajectory, **options: Any) -> list[RunResult]:
    """Run ``policy`` over ``realizations`` in lockstep (see :class:`Lockstep` for options)."""
    return Lockstep(scenario, policy, realizations, traj, **options).run()


#: The log a result keeps when only its metrics were asked for.
EMPTY_LOG = RunLog(*(np.zeros(0) for _ in range(12)))
