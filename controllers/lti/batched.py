"""The LTI designs for N runs in lockstep: :class:`BatchedLTI` (``LTIController.batched``).

One matrix product ``Z @ H.T`` over the stacked inputs of all runs, with the fused matrix of
:class:`controllers.lti.executor.LTIController` itself, so both executors run the same numbers
(within 1e-12: the batched product sums in another order). A design with a ``safety_signal``
input reports it as ``safety_active`` (:mod:`controllers.base`), as the single executor does.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.batched import BatchPolicy
from controllers.measurements import MEASUREMENTS, SAFETY_SIGNAL, safety_signals
from testbed.arm.kinematics import forward_kinematics
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: Rows per LTI product: small enough that OpenBLAS computes it on the calling thread. Above
#: its threshold (m n k >= 262144) it wakes worker threads that spin after the product and
#: take the CPUs from the physics threads (measured: 2.5x slower lockstep at N = 1000).
_GEMM_ROWS = 128


class BatchedLTI(BatchPolicy):
    """LTI designs: ``[x+; u] = H z`` for all N runs as one product ``Z @ H.T``.

    Uses the fused matrix of :class:`controllers.lti.executor.LTIController` itself (its ``layout``
    and reference rows), so both executors run the same numbers. Nonlinear input groups are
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
        self.diagnostics, self.safety_kind = controller.diagnostics, controller.safety_kind
        signal = [cols for group, cols, _ in self._nl if group == SAFETY_SIGNAL]
        # the safety signal of each buffer (a step's z), and a scratch for its non-zero test
        self._signal = [z[:, signal[0]] for z in self._z] if signal else []
        self._nonzero = np.zeros((n, 3), dtype=bool)

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        super().reset(contexts)
        self._contexts = list(contexts)
        self._rows = self._reference_rows(contexts)
        self._centres = np.array([ctx.barrier.centre for ctx in contexts], dtype=float)
        self._ring = contexts[0].barrier.ring_radius
        for z in self._z:
            z[:] = 0.0
        self._flip = 0

    def _reference_rows(self, contexts: Sequence[ControllerContext]) -> Array:
        """The stacked reference rows, (T, size) or (T, N, size).

        One set when the runs share one reference, else one per run (a reference governor's
        projected references).
        """
        first = contexts[0].reference
        self._template.reset(contexts[0])
        if all(ctx.reference is first for ctx in contexts):
            return self._template.reference_rows  # type: ignore[attr-defined]
        rows = []
        for ctx in contexts:
            self._template.reset(ctx)
            rows.append(self._template.reference_rows)  # type: ignore[attr-defined]
        return np.ascontiguousarray(np.stack(rows, axis=1))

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
            elif group == SAFETY_SIGNAL:
                z[:, cols] = safety_signals(meas[:, :3], self._centres, self._ring,
                                            params["activation_m"])
            else:
                self._write_each(group, params, k, meas, z[:, cols])
        for rows in self._blocks:
            np.matmul(z[rows, : self._width], self._ht, out=out[rows, : n + 3])
        return out[:, n : n + 3]

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step: each run's safety signal non-zero, (N, 1)."""
        if not self._signal:
            super().diagnose(out)
            return
        np.not_equal(self._signal[self._flip ^ 1], 0.0, out=self._nonzero)  # the step's z
        np.any(self._nonzero, axis=1, out=out[:, 0])

    def back_calculate(self, u_applied: Array) -> None:
        """Anti-windup for N runs: x+ += (u_applied - u_nom) L^T, after :meth:`step`.

        The same correction as :meth:`controllers.lti.executor.LTIController.back_calculate`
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
        write = MEASUREMENTS[group].write
        assert write is not None
        for i, ctx in enumerate(self._contexts):
            m, ref = meas[i], ctx.reference
            obs = Observation(k, k * CONTROL_PERIOD_S, m[:3], m[3:], ref.q[k], ref.qdot[k],
                              ref.qddot[k], m)
            write(obs, ctx, out[i], params)
