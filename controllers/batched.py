"""N controllers of one design stepped together: the batched-policy protocol and its forms.

The lockstep runner steps N plants at once and asks a :class:`BatchPolicy` for the N commands
of each control period. A controller class offers a vectorized policy by defining

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy

on the class itself (:func:`batched_policy` looks it up in the class's own namespace: a subclass
that changes ``step`` does not inherit its parent's vectorized form). Every other controller
runs as N independent copies in a loop (:class:`LoopedPolicy`), exactly as it would alone.

The vectorized forms here are :class:`BatchedPD` and :class:`BatchedCTC` (array arithmetic; M0(q)
and c0 from a batch of the nominal arm); the LTI designs' is
:class:`controllers.lti.batched.BatchedLTI` (one matrix product over the stacked states), the
CBF filter's and MPC's live with them. They equal the single executors bit for bit, except
where a batched matrix product sums in another order (LTI, CTC: within 1e-12).

Diagnostics (:mod:`controllers.base`) come the same way for N runs: a policy names its channels
in :attr:`BatchPolicy.diagnostics` and writes the (N, channels) flags of the last step with
:meth:`BatchPolicy.diagnose`; :class:`LoopedPolicy` asks each of its controllers.
"""

from __future__ import annotations

import abc
import copy
import time
from collections.abc import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from testbed.arm.model import CONTROL_PERIOD_S, NominalArm
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError


class BatchPolicy(abc.ABC):
    """N controllers of one design updated together: ``step(k, meas) -> (N, 3)`` commands."""

    name: str = "controller"
    command_level: CommandLevel = "velocity"
    #: Per-run wall time of the last step [s], when the policy measures it itself.
    cpu_s: Array | None = None
    #: Channels of :data:`controllers.base.DIAGNOSTIC_CHANNELS` reported, as ``Controller``'s.
    diagnostics: tuple[str, ...] = ()
    #: What ``safety_active`` marks ("" when it is not reported).
    safety_kind: str = ""
    #: The controller the policy was made from, which its runs' records name (knob, design;
    #: :mod:`testbed.runner.provenance`); None for commands from outside (the Gymnasium env).
    template: Controller | None = None

    def reset(self, contexts: Sequence[ControllerContext]) -> None:
        """Start N runs; ``contexts[i]`` is run i's (all share one reference)."""
        self._ref = contexts[0].reference

    @abc.abstractmethod
    def step(self, k: int, meas: Array) -> Array:
        """Commands (N, 3) for measured states ``meas`` (N, 6) = [q; qdot] at step k."""

    def diagnose(self, out: Array) -> None:
        """Write the last step's flags into ``out``, bool (N, len(diagnostics)).

        Called right after :meth:`step`, only when :attr:`diagnostics` is non-empty.

        Raises
        ------
        ControllerError
            If the policy names channels but does not write them.

        """
        if self.diagnostics:
            raise ControllerError(f"{self.name}: reports {self.diagnostics} but defines no "
                                  "diagnose(out)")


def copies(controller: Controller) -> Callable[[], Controller]:
    """A maker of fresh, independent copies of ``controller`` (``copy.deepcopy``).

    Controllers that work in views of their own buffers rebuild themselves on copy
    (``LTIController.__reduce__``), so a copy never shares state with its template.
    """
    return lambda: copy.deepcopy(controller)


class LoopedPolicy(BatchPolicy):
    """Any controllers: stepped one by one in a Python loop (exact, not vectorized).

    Parameters
    ----------
    controllers : sequence of Controller
        One controller per run, all of one design; they are reset and stepped themselves.

    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self._ctrls = list(controllers)
        first = self.template = self._ctrls[0]
        self.name, self.command_level = first.name, first.command_level
        if any(c.diagnostics != first.diagnostics for c in self._ctrls):
            raise ControllerError(f"{self.name}: the looped controllers report different "
                                  "diagnostics; one policy runs one design")
        self.diagnostics, self.safety_kind = first.diagnostics, first.safety_kind
        n = len(self._ctrls)
        self._u = np.zeros((n, 3))
        self._cpu = self.cpu_s = np.zeros(n)
        self._flags = np.zeros((n, len(self.diagnostics)), dtype=bool)
        self._rows = list(self._flags)  # each controller's row, made once (no view per step)

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        super().reset(contexts)
        for ctrl, ctx in zip(self._ctrls, contexts, strict=True):
            ctrl.reset(ctx)

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        ref, clock, cpu = self._ref, time.perf_counter, self._cpu
        q_d, qdot_d, qddot_d, t = ref.q[k], ref.qdot[k], ref.qddot[k], k * CONTROL_PERIOD_S
        for i, ctrl in enumerate(self._ctrls):
            m = meas[i]
            start = clock()
            self._u[i] = ctrl.step(Observation(k, t, m[:3], m[3:], q_d, qdot_d, qddot_d, m))
            cpu[i] = clock() - start
        return self._u

    def diagnose(self, out: Array) -> None:
        """Each controller's flags of the last step (``Controller.diagnose``), (N, channels)."""
        for ctrl, row in zip(self._ctrls, self._rows, strict=True):
            ctrl.diagnose(row)
        out[:] = self._flags


def batched_policy(controller: Controller, n: int, *, nthread: int = 0,
                   vectorize: bool = True) -> BatchPolicy:
    """The vectorized policy of ``controller`` for n runs, or n looped copies of it.

    Parameters
    ----------
    controller : Controller
        The template (never stepped itself).
    n : int
        Number of runs.
    nthread : int
        Threads a policy may use for its own MuJoCo batch (0: every CPU).
    vectorize : bool
        Use the class's own ``batched`` form when it has one.

    """
    form = type(controller).__dict__.get("batched") if vectorize else None
    if form is not None:
        policy: BatchPolicy = form(controller, n, nthread)
        policy.template = controller
        return policy
    make = copies(controller)
    return LoopedPolicy([make() for _ in range(n)])


def has_batched(controller: Controller) -> bool:
    """True when ``controller``'s own class defines a vectorized form."""
    return "batched" in type(controller).__dict__


class BatchedPD(BatchPolicy):
    """Velocity PD ``u = qdot_d + Kp (q_d - q)`` for N runs (bit for bit).

    Parameters
    ----------
    kp : float
        Position gain [1/s].

    """

    def __init__(self, name: str, kp: float) -> None:
        self.name, self._kp = name, kp
        self.command_level = "velocity"

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        return self._ref.qdot[k] + self._kp * (self._ref.q[k] - meas[:, :3])


class BatchedCTC(BatchPolicy):
    """Computed torque for N runs.

    M0(q) and c0(q, qdot) of all runs come from one ``forward`` of a batch of the nominal arm
    (the same MuJoCo functions ``NominalArm.dynamics`` calls).

    Parameters
    ----------
    name : str
        Controller name.
    kp, kd : float
        Position [1/s^2] and velocity [1/s] gains.
    n : int
        Number of runs.
    nthread : int
        Threads of the nominal-arm batch (0: every CPU).

    """

    def __init__(self, name: str, kp: float, kd: float, n: int, nthread: int = 0) -> None:
        self.name, self.command_level = name, "torque"
        self._kp, self._kd = kp, kd
        self._arm = NominalArm()
        model = self._arm.model
        self._batch = mujoco.batch.Batch(model, n, nthread=nthread)
        self._qpos, self._qvel = self._batch.bind("qpos"), self._batch.bind("qvel")
        self._m, self._bias = self._batch.bind("M"), self._batch.bind("qfrc_bias")
        rows = np.repeat(np.arange(model.nv), model.M_rownnz)
        self._lower = (rows, np.asarray(model.M_colind))
        self._full = np.zeros((n, model.nv, model.nv))
        self._batch.reset()

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        ref = self._ref
        q, qdot = meas[:, :3], meas[:, 3:]
        self._qpos[:] = q
        self._qvel[:] = qdot
        self._batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        rows, cols = self._lower
        self._full[:, rows, cols] = self._m
        self._full[:, cols, rows] = self._m
        accel = ref.qddot[k] + self._kd * (ref.qdot[k] - qdot) + self._kp * (ref.q[k] - q)
        tau = np.matmul(self._full, accel[:, :, None])[:, :, 0]
        return tau + (self._bias + self._arm.damping * qdot)
