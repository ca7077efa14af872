"""The allocation-free executor of a stored LTI controller (:class:`LTIController`).

The controller itself is data: :class:`controllers.lti.spec.LTISpec`, read from ``NAME.npz``
and its JSON sidecar by :func:`controllers.lti.spec.load_lti` (schema there). The executor
stacks ``G = [[A, B], [C, D]]`` once and updates ``[x+; u] = G [x; y]`` with one matrix
product into preallocated buffers each step. :meth:`LTIController.back_calculate` (anti-windup)
makes the state consistent with a command changed after the step (a safety filter, a clip).
A design with a ``safety_signal`` input reports ``safety_active`` (:mod:`controllers.base`):
the steps where that signal is non-zero, read from the step's own input buffer.
Other people's controllers come in through :mod:`controllers.lti.python_control` and
:mod:`controllers.lti.matlab`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.base import SAFETY_ACTIVE, Controller, ControllerContext, Observation
from controllers.batched import BatchPolicy
from controllers.lti.batched import BatchedLTI
from controllers.lti.spec import LTISpec
from controllers.measurements import (
    MEASUREMENTS,
    SAFETY_SIGNAL,
    RowSource,
    Writer,
    safety_signal_kind,
)
from testbed.arm.types import Array
from testbed.errors import ControllerError

__all__ = ["LTIController"]

#: The input group that back-calculation corrects: the error channel of the command.
ERROR_CHANNEL = "tracking_error"
#: Largest condition number of the error channel's feedthrough D_e accepted for D_e^-1.
_MAX_FEEDTHROUGH_COND = 1e8


@dataclass(frozen=True)
class FusedLayout:
    """Layout of the executor's fused update ``[x+; u] = H z``.

    z = [x (order); q; qdot (``state``); r[k] (``reference``); nonlinear inputs
    (``nonlinear``, in ``spec.inputs`` order)]; the first ``order`` rows of H give x+, the
    last three the command u.
    """

    H: Array
    order: int
    state: slice
    reference: slice
    nonlinear: slice


class LTIController(Controller):
    """Runs an :class:`LTISpec`: x+ = A x + B y, u = C x + D y (+ feedforward).

    The update is fused: every state-linear input group is y_g = S_g [q; qdot] + r_g[k], so
    with z = [x; q; qdot; r[k]; y_nl] the whole step is ``[x+; u] = H z``: one ``np.dot``
    into a preallocated buffer. The reference rows r[k] (including the feedforward) are
    stacked once per run at :meth:`reset`, and two buffers alternate so the state is never
    copied. No array is allocated per step.
    """

    def __init__(self, spec: LTISpec) -> None:
        self.spec = spec
        self.name = spec.name
        self.command_level = spec.command_level
        n = spec.order
        groups = list(spec.inputs)
        sizes = [MEASUREMENTS[g].size for g in groups]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        g_x = np.vstack([spec.A, spec.C])
        g_y = np.vstack([spec.B, spec.D])
        state_cols = np.zeros((n + 3, 6))
        ref_cols, nl_cols = [], []
        self._ref_sources: list[RowSource] = []
        self._nl: list[tuple[Writer, int, int, dict[str, float]]] = []
        nl_size = 0
        for g, lo, hi in zip(groups, offsets[:-1], offsets[1:], strict=True):
            meas = MEASUREMENTS[g]
            block = g_y[:, lo:hi]
            if meas.linear:
                assert meas.state_gain is not None
                state_cols += block @ meas.state_gain
                if meas.reference is not None:
                    ref_cols.append(block)
                    self._ref_sources.append(meas.reference)
            else:
                assert meas.write is not None
                nl_cols.append(block)
                params = dict(spec.input_params.get(g, {}))
                self._nl.append((meas.write, nl_size, nl_size + meas.size, params))
                nl_size += meas.size
        if spec.feedforward:
            ff = MEASUREMENTS[spec.feedforward]
            if not ff.linear or ff.reference is None or np.any(ff.state_gain):
                raise ControllerError(
                    f"{self.name}: feedforward group {spec.feedforward!r} must be a pure "
                    "reference signal"
                )
            ref_cols.append(np.vstack([np.zeros((n, 3)), np.eye(3)]))
            self._ref_sources.append(ff.reference)
        self._H = np.ascontiguousarray(np.hstack([g_x, state_cols, *ref_cols, *nl_cols]))
        self._n = n
        self._ref_slice = slice(n + 6, n + 6 + sum(c.shape[1] for c in ref_cols))
        self._nl_start = self._ref_slice.stop
        width = self._H.shape[1]
        self._buffers = [np.zeros(max(width, n + 3)) for _ in range(2)]
        self._views = [
            (buf[:width], buf[n : n + 6], buf[self._ref_slice], buf[self._nl_start : width],
             buf[: n + 3], buf[n : n + 3])
            for buf in self._buffers
        ]
        self._rows = np.zeros((0, 0))
        self._flip = 0
        self._context: ControllerContext | None = None
        self._signal = self._safety_views(groups)
        self._aw_gain: Array | None = None
        self._aw_delta = np.zeros(3)
        self._aw_dx = np.zeros(n)

    def _safety_views(self, groups: list[str]) -> list[Array]:
        """The safety signal's part of each buffer's z (none without that input)."""
        if SAFETY_SIGNAL not in groups:
            return []
        self.diagnostics = (SAFETY_ACTIVE,)
        self.safety_kind = safety_signal_kind(
            float(self.spec.input_params[SAFETY_SIGNAL]["activation_m"]))
        before = groups[: groups.index(SAFETY_SIGNAL)]
        lo = self._nl_start + sum(MEASUREMENTS[g].size for g in before
                                  if not MEASUREMENTS[g].linear)
        return [buf[lo : lo + MEASUREMENTS[SAFETY_SIGNAL].size] for buf in self._buffers]

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step: its safety signal was non-zero (out (1,))."""
        if not self._signal:
            super().diagnose(out)
            return
        s = self._signal[self._flip ^ 1]  # the z of the last step
        out[0] = s[0] != 0.0 or s[1] != 0.0 or s[2] != 0.0

    def __reduce__(self) -> tuple[type, tuple[LTISpec]]:
        """Copies and pickles are rebuilt from the spec (fresh buffers, not yet reset).

        A plain ``copy.deepcopy`` would copy the buffers but not the views into them.
        """
        return (type(self), (self.spec,))

    @property
    def layout(self) -> FusedLayout:
        """The fused update ``[x+; u] = H z`` and where each part of z lives."""
        h = self._H.view()
        h.setflags(write=False)
        return FusedLayout(H=h, order=self._n, state=slice(self._n, self._n + 6),
                           reference=self._ref_slice,
                           nonlinear=slice(self._nl_start, self._H.shape[1]))

    @property
    def reference_rows(self) -> Array:
        """The stacked reference rows r[k] of the current run (set by :meth:`reset`)."""
        return self._rows

    def reset(self, context: ControllerContext) -> None:
        """Zero the state, stack the reference rows of this run, check the period."""
        if not np.isclose(context.dt, self.spec.dt, rtol=0, atol=1e-12):
            raise ControllerError(
                f"{self.name}: designed for dt = {self.spec.dt} s, the loop runs at {context.dt} s"
            )
        self._context = context
        parts = [source(context.reference) for source in self._ref_sources]
        n_rows = len(context.reference.t)
        self._rows = np.ascontiguousarray(
            np.hstack(parts) if parts else np.zeros((n_rows, 0)), dtype=float
        )
        for buf in self._buffers:
            buf[:] = 0.0
        self._flip = 0

    def step(self, obs: Observation) -> Array:
        """Command for this period: a view of an internal buffer, valid until the next call."""
        ctx = self._context
        if ctx is None:
            raise ControllerError(f"{self.name}: step called before reset")
        z, state, ref, nl, _, _ = self._views[self._flip]
        self._flip ^= 1
        _, _, _, _, out, u = self._views[self._flip]
        state[:] = obs.state
        ref[:] = self._rows[obs.k]
        for write, lo, hi, params in self._nl:
            write(obs, ctx, nl[lo:hi], params)
        np.dot(self._H, z, out=out)
        return u

    @property
    def next_state(self) -> Array:
        """The state x [-] the next :meth:`step` will use (read-only view)."""
        x = self._buffers[self._flip][: self._n]
        x.setflags(write=False)
        return x

    @property
    def back_calculation_gain(self) -> Array:
        """L = B_e D_e^-1 (order, 3) [state units per rad/s]: see :meth:`back_calculate`.

        B_e, D_e are the columns of B and D of the error channel (``tracking_error``).

        Raises
        ------
        ControllerError
            If the spec has no ``tracking_error`` input, or D_e is singular.

        """
        if self._aw_gain is not None:
            return self._aw_gain
        cols = self._error_columns("back-calculation")
        d_e, b_e = self.spec.D[:, cols], self.spec.B[:, cols]
        if not np.linalg.cond(d_e) < _MAX_FEEDTHROUGH_COND:
            raise ControllerError(f"{self.name}: the feedthrough of {ERROR_CHANNEL!r} is "
                                  "singular; back-calculation needs D_e^-1")
        gain: Array = np.asarray(np.linalg.solve(d_e.T, b_e.T).T, dtype=float)  # B_e D_e^-1
        gain.setflags(write=False)
        self._aw_gain = gain
        return gain

    def _error_columns(self, purpose: str) -> slice:
        """The columns of B and D that the ``tracking_error`` input enters."""
        spec = self.spec
        if ERROR_CHANNEL not in spec.inputs:
            raise ControllerError(f"{self.name}: {purpose} needs a {ERROR_CHANNEL!r} input, the "
                                  f"inputs are {spec.inputs}")
        lo = sum(MEASUREMENTS[g].size for g in spec.inputs[: spec.inputs.index(ERROR_CHANNEL)])
        return slice(lo, lo + MEASUREMENTS[ERROR_CHANNEL].size)

    @property
    def error_feedthrough(self) -> Array:
        """D_e (3, 3) [rad/s per rad]: the command's direct answer to the tracking error.

        The gain of model recovery anti-windup (:mod:`controllers.safety.antiwindup`).

        Raises
        ------
        ControllerError
            If the spec has no ``tracking_error`` input.

        """
        d_e: Array = np.array(self.spec.D[:, self._error_columns("model recovery")], dtype=float)
        d_e.setflags(write=False)
        return d_e

    def back_calculate(self, u_applied: Array) -> None:
        """Anti-windup: make the state consistent with the command actually applied.

        Call it after :meth:`step`, with the command that went out instead of its output.
        With the other inputs y_o and the feedforward held, the step computed

            x+ = A x + B_e e + B_o y_o,     u_nom = C x + D_e e + D_o y_o + ff.

        The error that would have produced ``u_applied`` from the same x, y_o and ff is
        e* = e + D_e^-1 (u_applied - u_nom); updating with e* instead of e gives

            x+ = A x + B_e e + B_o y_o + B_e D_e^-1 (u_applied - u_nom),

        so x+ is corrected in place by L (u_applied - u_nom), L = :attr:`back_calculation_gain`
        (exactly zero when u_applied = u_nom). While the command is held at u_a, the state runs
        x+ = (A - L C) x + L (u_a - ff - D_o y_o) and no longer integrates the error that u_a
        cannot remove; the eigenvalues of A - L C are the zeros of the controller from e to u.

        ``mu`` (sidecar: inputs ``tracking_error`` only, feedforward ``reference_velocity``):
        no y_o, D_e = D (3 x 3, condition number 3.9), ff = qdot_d, e = q_d - q, so
        x+ = A x + B e + B D^-1 (u_a - u_nom). Its zeros: three at z = -1 (Tustin's image of
        s = inf), the slowest at -1.45 to -2.16 rad/s, which sets how long the held state takes
        to unload after the hold (the ~2 mm, ~0.45 s tail in
        tests/controllers/safety/test_antiwindup.py).

        Parameters
        ----------
        u_applied : array (3,)
            The command sent for this period [rad/s].

        """
        gain = self.back_calculation_gain
        buf = self._buffers[self._flip]  # holds x+ (next state) and u_nom of the last step
        n = self._n
        np.subtract(u_applied, buf[n : n + 3], out=self._aw_delta)
        np.dot(gain, self._aw_delta, out=self._aw_dx)
        buf[:n] += self._aw_dx

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """The same controller for n runs as one matrix product per step (``BatchedLTI``)."""
        return BatchedLTI(self, n)
