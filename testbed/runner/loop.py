"""The one closed loop: N plants in a MuJoCo batch, N controllers as one policy, in lockstep.

Each control period k: the true states [q; qdot] are logged, the scenario's sensor noise is
added (the measured states), the policy returns the N commands, the commands and the
disturbance torque are written, and the batch advances every plant by the physics substeps of
one period (``Batch.rollout``, in C with the GIL released), recording the actuator torque of
the first substep. :func:`testbed.runner.simulate` is this loop with N = 1 and the controller
itself as the policy; :func:`testbed.runner.run_batch` is it with N seeds.

Divergence ends a run early and is recorded, never raised: a MuJoCo warning (bad ctrl, qacc,
qvel or qpos) stops that plant at once and the run keeps the steps before it (never MuJoCo's
reset state), with the time of the step it failed in; a non-finite state, a joint speed above
:data:`RUNAWAY_SPEED`, a non-finite command, or a tracking error above
:data:`UNSTABLE_ERROR_M` (a loop that stopped tracking: "unstable") is checked every
:data:`CHECK_EVERY` steps. Failure times come from the step count, not from MuJoCo's clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from controllers.batched import BatchPolicy
from testbed.arm.kinematics import end_effector_offset
from testbed.arm.model import CONTROL_PERIOD_S, actuator_ids, substeps
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.errors import ModelError
from testbed.runner.context import make_contexts
from testbed.runner.log import RunLog, RunResult
from testbed.runner.metrics import finish_run
from testbed.runner.plant import SinglePlant, batch_plant, make_plant
from testbed.scenarios import Realization, Scenario

#: Joint speed beyond which the run counts as diverged [rad/s].
RUNAWAY_SPEED = 50.0
#: End-effector tracking error beyond which the run counts as unstable [m]: four times the
#: largest error of any design on ``paper`` (about 7 cm, on the obstacle detour), and twice the
#: path's radius, so a loop still tracking never reaches it.
UNSTABLE_ERROR_M = 0.3
#: Steps between the state and command checks.
CHECK_EVERY = 10
#: MuJoCo warnings that end a run.
BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BAD = sorted(int(w) for w in BAD_WARNINGS)
if _BAD != list(range(_BAD[0], _BAD[0] + len(_BAD))):  # one slice of the counters: a cheap view
    raise ImportError(f"MuJoCo's bad-state warnings are not contiguous: {_BAD}")
#: The bad-state warnings as a slice of ``Batch.warning[:, :, 1]`` (the counters).
_BAD_SLICE = slice(_BAD[0], _BAD[-1] + 1)
#: Control steps of sensor noise drawn per run at a time (bounds the noise buffer's memory).
_NOISE_BLOCK = 1000
#: ``frame_callback(model, data, k)``: called after every control step of a single run.
FrameCallback = Callable[[mujoco.MjModel, mujoco.MjData, int], None]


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
        self._frame_data: mujoco.MjData | None = None  # reused for the frames of a batch
        level = policy.command_level
        if nsim == 1:  # a plain MjData: the same numbers at half the per-step cost of a batch
            base = make_plant(scenario, self.realizations[0], level)
            self.batch: SinglePlant | mujoco.batch.Batch = SinglePlant(base)
        else:
            base, self.batch = batch_plant(scenario, self.realizations, level, nthread)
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
        # (run, warning, [lastinfo, number]): a live view of the bad-state counters
        counts = batch.warning_counts if isinstance(batch, SinglePlant) else batch.warning[:, :, 1]
        self._bad = counts[:, _BAD_SLICE]
        self.warned = self._bad.copy()
        self._warned_bytes = self.warned.tobytes()  # a sub-microsecond per-step comparison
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
            warned = [int(i) for i in exc.ids]
        else:
            warned = []
        first = self.record["qfrc_actuator"][:, 0]
        if ids is None:
            self.tau[k] = first
        else:
            self.tau[k, ids] = first
        if warned or self._bad.tobytes() != self._warned_bytes:  # MuJoCo flagged a bad state
            rose = (self._bad > self.warned).any(axis=1) & self.active
            rose[warned] = self.active[warned]
            self._stop_warned(k, np.flatnonzero(rose).tolist())
        if self.frame_callback is not None and self.active[0]:
            plant = self.batch
            if isinstance(plant, SinglePlant):
                self.frame_callback(plant.model, plant.data, k)
            else:
                data = plant.get_data(0, self._frame_data)
                self._frame_data, model = data, plant.get_model(0)
                mujoco.mj_forward(model, data)
                self.frame_callback(model, data, k)

    def _stop_warned(self, k: int, runs: Sequence[int]) -> None:
        """End the runs whose MuJoCo warning counters rose during step k (kept: steps < k)."""
        t = k * CONTROL_PERIOD_S
        for i in runs:
            rose = np.flatnonzero(self._bad[i] > self.warned[i])
            name = mujoco.mjtWarning(_BAD[int(rose[0])]).name if rose.size else "warning"
            self.failures[i] = f"MuJoCo warning {name} in the step at t = {t:.3f} s"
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
        ref = self.traj.p[k + 1]
        error = end_effector_offset(qpos[:, 0], qpos[:, 1], qpos[:, 2], ref[0], ref[1], np.cos,
                                    np.sin, np.hypot)[2]
        bad = (~(speed <= RUNAWAY_SPEED) | ~np.isfinite(qpos).all(axis=1) | ~u_ok
               | ~(error <= UNSTABLE_ERROR_M))  # NaN compares False: bad
        if not bad.any():
            return
        idx = np.flatnonzero(self.active) if ids is None else ids
        finite = np.asarray(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1))
        u_ok = np.asarray(u_ok)
        for j in np.flatnonzero(bad):
            self.failures[int(idx[j])] = self._reason(k, bool(finite[j]), float(speed[j]),
                                                      bool(u_ok[j]), float(error[j]))
            self.k_run[int(idx[j])] = k + 1
        self._deactivate(idx[bad].tolist())

    @staticmethod
    def _reason(k: int, finite: bool, speed: float, u_ok: bool, error: float) -> str:
        """Why a run failed the check after step k (the first reason that applies)."""
        t = (k + 1) * CONTROL_PERIOD_S
        if not finite:
            return f"non-finite state at t = {t:.3f} s"
        if speed > RUNAWAY_SPEED:
            return f"runaway joint speed {speed:.1f} rad/s > {RUNAWAY_SPEED} at t = {t:.3f} s"
        if not u_ok:
            return f"controller returned a non-finite command near t = {k * CONTROL_PERIOD_S:.3f} s"
        return (f"unstable: tracking error {error:.3f} m > {UNSTABLE_ERROR_M} m at "
                f"t = {t:.3f} s")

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
