"""The one closed loop: N plants in a MuJoCo batch, N controllers as one policy, in lockstep.

Each control period k: the true states [q; qdot] are logged, the scenario's sensor noise is
added (the measured states), the policy returns the N commands, the commands and the
disturbance torque are written, and the batch advances every plant by the physics substeps of
one period (``Batch.rollout``, in C with the GIL released), recording the actuator torque of
the first substep. :func:`testbed.runner.simulate` is this loop with N = 1 and the controller
itself as the policy; :func:`testbed.runner.run_batch` is it with N seeds.

The steps of a period are public, and :meth:`Lockstep.run` is nothing but them in a loop, so a
caller that brings its own commands (the Gymnasium env, :mod:`testbed.envs.gymnasium`) steps
the same loop: :meth:`~Lockstep.begin` (the plants on the reference start), then per period
:meth:`~Lockstep.observe` (log the true state, return the measured one),
:meth:`~Lockstep.act` (the policy's commands, timed, and its diagnostics logged) and
:meth:`~Lockstep.advance` (the command and disturbance written, the physics of one period, the
divergence checks), while :attr:`~Lockstep.running`; :meth:`~Lockstep.results` at any time.

Divergence ends a run early and is recorded, never raised (:mod:`testbed.runner.divergence`:
MuJoCo's bad-state warnings at once, non-finite or runaway states, non-finite commands and lost
tracking every ``CHECK_EVERY`` steps).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from controllers.base import DIAGNOSTIC_CHANNELS, SAFETY_ACTIVE
from controllers.batched import BatchPolicy
from testbed.arm.model import actuator_ids, substeps
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.errors import ControllerError, ModelError
from testbed.runner.context import make_contexts
from testbed.runner.divergence import CHECK_EVERY, Runs
from testbed.runner.log import RunLog, RunResult
from testbed.runner.metrics import finish_run
from testbed.runner.plant import SinglePlant, batch_plant, make_plant
from testbed.runner.provenance import policy_provenance
from testbed.scenarios import Realization, Scenario

#: Control steps of sensor noise drawn per run at a time (bounds the noise buffer's memory).
_NOISE_BLOCK = 1000
#: ``frame_callback(model, data, k)``: called after every control step of a single run.
FrameCallback = Callable[[mujoco.MjModel, mujoco.MjData, int], None]


class Lockstep:
    """One lockstep run of a policy over N realizations (build it, then :meth:`run`).

    Or step it yourself, as :meth:`run` does (module docstring): :meth:`begin`, then while
    :attr:`running` :meth:`observe`, :meth:`act` (or commands of your own) and :meth:`advance`;
    under ``np.errstate(all="ignore")`` as :meth:`run`, since diverging runs are detected, not
    warned about. :attr:`k` is the step the next :meth:`observe` logs.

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
    disturbance : array, optional
        The disturbance torque per step [N m], (n, 3) for every run or (n, N, 3) per run (n
        = len(traj.t) - 1); default the scenario's.

    """

    def __init__(self, scenario: Scenario, policy: BatchPolicy,
                 realizations: Sequence[Realization], traj: JointTrajectory, *,
                 nthread: int = 0, keep_logs: bool = True,
                 frame_callback: FrameCallback | None = None,
                 disturbance: Array | None = None) -> None:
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
        self.k = 0
        self._schedule(disturbance, nsim)
        self.noisy = bool(np.any(self.scenario.noise.std > 0))
        self.channels = tuple(policy.diagnostics) if keep_logs else ()  # logged diagnostics
        if not set(self.channels) <= set(DIAGNOSTIC_CHANNELS):
            raise ControllerError(f"{policy.name}: diagnostics {self.channels} are not among "
                                  f"the log's channels {DIAGNOSTIC_CHANNELS}")
        self._buffers(nsim)

    def _schedule(self, disturbance: Array | None, nsim: int) -> None:
        """The disturbance torque per step and the steps it switches on and off."""
        n = self.n
        tau_d = (self.scenario.disturbance.torque(self.traj.t[:n]) if disturbance is None
                 else np.asarray(disturbance, dtype=float))
        if tau_d.shape not in ((n, 3), (n, nsim, 3)):
            raise ModelError(f"disturbance must be ({n}, 3) or ({n}, {nsim}, 3) [N m], got "
                             f"shape {tau_d.shape}")
        self.tau_d = tau_d
        on = np.flatnonzero(np.any(tau_d != 0, axis=tuple(range(1, tau_d.ndim))))
        self.k_on, self.k_off = (int(on[0]), int(on[-1]) + 1) if on.size else (n, n)

    def _buffers(self, nsim: int) -> None:
        n = self.n
        self.state = np.empty((n, nsim, 6))  # true [q; qdot] at each control instant
        self.meas = np.empty((n, nsim, 6)) if self.noisy and self.keep_logs else None
        self.meas_row = np.empty((nsim, 6))
        self.u, self.tau = np.empty((n, nsim, 3)), np.empty((n, nsim, 3))
        self.cpu = np.zeros((n, nsim))  # stays 0 where no policy is timed (commands from outside)
        self.diag = np.zeros((n, nsim, len(self.channels)), dtype=bool) if self.channels else None
        self.noise = np.empty((0, nsim, 6))
        self.runs = Runs(nsim, n)  # which runs go on, why the others stopped
        self.record = {"qfrc_actuator": np.empty((nsim, self.n_sub, 3))}

    def run(self) -> list[RunResult]:
        """Step every run to the end (or its failure); one result per realization."""
        with np.errstate(all="ignore"):  # diverging runs are detected, not warned about
            self.begin()
            while self.running:
                self.advance(self.act(self.observe()))
        return self.results()

    @property
    def running(self) -> bool:
        """Whether a step is left to take: some run still active and k < n."""
        return bool(self.runs.n_active) and self.k < self.n

    @property
    def failures(self) -> list[str | None]:
        """Why each run stopped early (None: it did not, so far)."""
        return self.runs.failures

    def begin(self) -> None:
        """Start every run: the plants on the reference start (q_d, qdot_d of step 0), k = 0."""
        batch, traj = self.batch, self.traj
        self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        self._qfrc = batch.bind("qfrc_applied")
        batch.reset()
        self._qpos[:] = traj.q[0]
        self._qvel[:] = traj.qdot[0]
        batch.forward()
        # (run, warning, [lastinfo, number]): a live view of the bad-state counters
        counts = batch.warning_counts if isinstance(batch, SinglePlant) else batch.warning[:, :, 1]
        self.runs.watch(counts)
        self.k = 0

    def observe(self) -> Array:
        """Log the true states of step k; the measured states (N, 6) = [q; qdot] [rad, rad/s].

        The array is the loop's own (a log row or a buffer): read it before the next call.
        """
        k = self.k
        row = self.state[k]
        row[:, :3] = self._qpos
        row[:, 3:] = self._qvel
        return self._measure(k, row) if self.noisy else row

    def act(self, meas: Array) -> Array:
        """The policy's commands (N, 3) for step k; its time and diagnostics logged."""
        k, policy = self.k, self.policy
        start = time.perf_counter()
        u = policy.step(k, meas)
        elapsed = time.perf_counter() - start
        self.cpu[k] = policy.cpu_s if policy.cpu_s is not None else elapsed / self.runs.n_active
        if self.diag is not None:
            policy.diagnose(self.diag[k])
        return u

    def advance(self, u: Array) -> None:
        """Step k with commands ``u`` (N, 3), then k + 1.

        The commands are logged and written with the disturbance torque, the active runs take
        one control period of physics, and the runs that diverged stop.
        """
        k = self.k
        self.u[k] = u
        self.command[:] = u
        if self.k_on <= k < self.k_off:
            self._qfrc[:] = self.tau_d[k]
        elif k == self.k_off:
            self._qfrc[:] = 0.0
        self._physics(k)
        if k % CHECK_EVERY == CHECK_EVERY - 1 or k == self.n - 1:
            window = self.u[k - (k % CHECK_EVERY) : k + 1]
            if self.runs.check(k, self._qpos, self._qvel, window, self.traj.p[k + 1]):
                self._resize()
        self.k = k + 1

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

    def _physics(self, k: int) -> None:
        """One control period of physics for the active runs; the torque of its first substep."""
        ids = self.runs.ids
        try:
            self.batch.rollout(self.n_sub, record=("qfrc_actuator",), ids=ids, out=self.record)
        except mujoco.batch.SimulationError as exc:
            raised = [int(i) for i in exc.ids]
        else:
            raised = []
        first = self.record["qfrc_actuator"][:, 0]
        if ids is None:
            self.tau[k] = first
        else:
            self.tau[k, ids] = first
        if self.runs.warned_in(k, raised):  # MuJoCo flagged a bad state
            self._resize()
        if self.frame_callback is not None and self.runs.active[0]:
            plant = self.batch
            if isinstance(plant, SinglePlant):
                self.frame_callback(plant.model, plant.data, k)
            else:
                data = plant.get_data(0, self._frame_data)
                self._frame_data, model = data, plant.get_model(0)
                mujoco.mj_forward(model, data)
                self.frame_callback(model, data, k)

    def _resize(self) -> None:
        """The rollout's record buffer for the runs now active."""
        self.record = {"qfrc_actuator": np.empty((self.runs.n_active, self.n_sub, 3))}

    def results(self) -> list[RunResult]:
        """One result per realization over the steps run so far (k, or up to its failure)."""
        policy, results = self.policy, []
        made = policy_provenance(policy, self.scenario)  # what every record names
        for i, real in enumerate(self.realizations):
            kr = min(int(self.runs.k_run[i]), self.k)
            run_state = np.ascontiguousarray(self.state[:kr, i])  # the (N, 6) layout of a run
            measured = run_state if self.meas is None else np.ascontiguousarray(self.meas[:kr, i])
            result = finish_run(
                self.scenario, policy.name, policy.command_level, real.seed, real, self.traj,
                state=run_state, measured=measured, u=np.ascontiguousarray(self.u[:kr, i]),
                tau=np.ascontiguousarray(self.tau[:kr, i]),
                cpu=np.ascontiguousarray(self.cpu[:kr, i]), failure=self.runs.failures[i],
            )
            result.metrics.update(made)
            if not self.keep_logs:
                result.log = EMPTY_LOG
            elif self.diag is not None:
                result.log = self._with_diagnostics(result.log, i, kr)
            results.append(result)
        return results

    def _with_diagnostics(self, log: RunLog, i: int, kr: int) -> RunLog:
        """Run i's log with the diagnostics of its ``kr`` steps."""
        assert self.diag is not None
        flags = {c: np.ascontiguousarray(self.diag[:kr, i, j])
                 for j, c in enumerate(self.channels)}
        kind = self.policy.safety_kind if SAFETY_ACTIVE in flags else ""
        return dataclasses.replace(log, safety_kind=kind, **flags)


def lockstep(scenario: Scenario, policy: BatchPolicy, realizations: Sequence[Realization],
             traj: JointTrajectory, **options: Any) -> list[RunResult]:
    """Run ``policy`` over ``realizations`` in lockstep (see :class:`Lockstep` for options)."""
    return Lockstep(scenario, policy, realizations, traj, **options).run()


#: The log a result keeps when only its metrics were asked for.
_NO_STEPS = np.zeros(0)
EMPTY_LOG = RunLog(t=_NO_STEPS, q=_NO_STEPS, qdot=_NO_STEPS, q_d=_NO_STEPS, q_measured=_NO_STEPS,
                   u=_NO_STEPS, tau=_NO_STEPS, p_e=_NO_STEPS, p_ref=_NO_STEPS, h=_NO_STEPS,
                   clearance=_NO_STEPS, cpu_s=_NO_STEPS)
