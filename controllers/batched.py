"""N controllers of one design stepped together: the batched-policy protocol and its forms.

The lockstep runner steps N plants at once and asks a :class:`BatchPolicy` for the N commands
of each control period. A controller class offers a vectorized policy by defining

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy

on the class itself (:func:`batched_policy` looks it up in the class's own namespace: a subclass
that changes ``step`` does not inherit its parent's vectorized form). Every other controller
runs as N independent copies in a loop (:class:`LoopedPolicy`), exactly as it would alone.

The vectorized forms here are :class:`BatchedLTI` (one matrix product over the stacked states),
:class:`BatchedPD` and :class:`BatchedCTC` (array arithmetic; M0(q) and c0 from a batch of the
nominal arm). They equal the single executors bit for bit, except where a batched matrix
product sums in another order (LTI, CTC: within 1e-12).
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
from controllers.measurements import MEASUREMENTS, safety_signals
from testbed.arm.kinematics import forward_kinematics
from testbed.arm.model import CONTROL_PERIOD_S, NominalArm
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError

#: Rows per LTI product: small enough that OpenBLAS computes it on the calling thread. Above
#: its threshold (m n k >= 262144) it wakes worker threads that spin after the product and
#: take the CPUs from the physics threads (measured: 2.5x slower lockstep at N = 1000).
_GEMM_ROWS = 128


class BatchPolicy(abc.ABC):
    """N controllers of one design updated together: ``step(k, meas) -> (N, 3)`` commands."""

    name: str = "controller"
    command_level: CommandLevel = "velocity"
    #: Per-run wall time of the last step [s], when the policy measures it itself.
    cpu_s: Array | None = None

    def reset(self, contexts: Sequence[ControllerContext]) -> None:
        """Start N runs; ``contexts[i]`` is run i's (all share one reference)."""
        self._ref = contexts[0].reference

    @abc.abstractmethod
    def step(self, k: int, meas: Array) -> Array:
        """Commands (N, 3) for measured states ``meas`` (N, 6) = [q; qdot] at step k."""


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
        self.name, self.command_level = self._ctrls[0].name, self._ctrls[0].command_level
        n = len(self._ctrls)
        self._u = np.zeros((n, 3))
        self._cpu = self.cpu_s = np.zeros(n)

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
        return form(controller, n, nthread)
    make = copies(controller)
    return LoopedPolicy([make() for _ in range(n)])


def has_batched(controller: Controller) -> bool:
    """True when ``controller``'s own class defines a vectorized form."""
    return "batched" in type(controller).__dict__


class BatchedLTI(BatchPolicy):
    """LTI designs: ``[x+; u] = H z`` for all N runs as one product ``Z @ H.T``.

    Uses the fused matrix of :class:`controllers.lti.LTIController` itself (its ``layout`` and
    reference rows), so both executors run the same numbers. Nonlinear input groups are
    vectorized for ``barrier_h`` and ``safety_signal`` and filled run by run (exactly, with
    the group's own writer) otherwise.
    """

    def __init__(self, controller: Controller, n: int) -> None:
        self.name, self.command_level = controller.name, controller.command_level
        self._template = copy.deepcopy(controller)  # private buffers, same fused matrix
        layout = self._template.layout  # type: ignore[attr-defined]
        spec = self._template.spec  # type: ignore[attr-defined]
        h = layout.H
        self._ht = np.ascontiguousarray(h.T)
        self._n, self._width = layout.order, h.shape[1]
        self._ref_cols = layout.reference
        start = layout.nonlinear.start
        self._nl: list[tuple[str, slice, dict[str, float]]] = []
        for group in spec.inputs:
            meas = MEASUREMENTS[group]
            if not meas.linear:
                cols = slice(start, start + meas.size)
                self._nl.append((group, cols, dict(spec.input_params.get(group, {}))))
                start += meas.size
        if start != self._width or h.shape[0] != self._n + 3:
            raise ControllerError(f"{self.name}: fused LTI layout not understood by the batch")
        self._z = [np.zeros((n, max(self._width, self._n + 3))) for _ in range(2)]
        self._blocks = [slice(lo, lo + _GEMM_ROWS) for lo in range(0, n, _GEMM_ROWS)]
        self._flip = 0
        self._aw_gain_t: Array | None = None  # L^T of back_calculate, built on first use

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        super().reset(contexts)
        self._contexts = list(contexts)
        self._template.reset(contexts[0])  # stacks the reference rows (shared by all runs)
        self._rows = self._template.reference_rows  # type: ignore[attr-defined]
        self._centres = np.array([ctx.barrier.centre for ctx in contexts], dtype=float)
        self._ring = contexts[0].barrier.ring_radius
        for z in self._z:
            z[:] = 0.0
        self._flip = 0

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        n = self._n
        z = self._z[self._flip]
        self._flip ^= 1
        out = self._z[self._flip]
        z[:, n : n + 6] = meas
        z[:, self._ref_cols] = self._rows[k]
        for group, cols, params in self._nl:
            if group == "barrier_h":
                p = forward_kinematics(meas[:, :3]) - self._centres
                z[:, cols.start] = np.linalg.norm(p, axis=-1) - self._ring
            elif group == "safety_signal":
                z[:, cols] = safety_signals(meas[:, :3], self._centres, self._ring,
                                            params["activation_m"])
            else:
                self._write_each(group, params, k, meas, z[:, cols])
        for rows in self._blocks:
            np.matmul(z[rows, : self._width], self._ht, out=out[rows, : n + 3])
        return out[:, n : n + 3]

    def back_calculate(self, u_applied: Array) -> None:
        """Anti-windup for N runs: x+ += (u_applied - u_nom) L^T, after :meth:`step`.

        The same correction as :meth:`controllers.lti.LTIController.back_calculate`
        (L = B_e D_e^-1, derivation there), row by row; ``u_applied`` (N, 3) [rad/s].
        """
        if self._aw_gain_t is None:
            gain = self._template.back_calculation_gain  # type: ignore[attr-defined]
            self._aw_gain_t = np.ascontiguousarray(gain.T)
        out, n = self._z[self._flip], self._n  # x+ and u_nom of the last step
        for rows in self._blocks:  # row blocks, as in step (OpenBLAS threads stay asleep)
            out[rows, :n] += (u_applied[rows] - out[rows, n : n + 3]) @ self._aw_gain_t

    def _write_each(self, group: str, params: dict[str, float], k: int, meas: Array,
                    out: Array) -> None:
        write, ref = MEASUREMENTS[group].write, self._ref
        assert write is not None
        for i, ctx in enumerate(self._contexts):
            m = meas[i]
            obs = Observation(k, k * CONTROL_PERIOD_S, m[:3], m[3:], ref.q[k], ref.qdot[k],
                              ref.qddot[k], m)
            write(obs, ctx, out[i], params)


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
