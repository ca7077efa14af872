"""N linear MPCs in lockstep: the QP data of all runs at once, then N warm-started solves.

:class:`BatchedMPC` is the vectorized form of :class:`controllers.mpc.controller.MPC`
(``MPC.batched``). Per step, the predictions, the barrier linearization of all N Np points (one
``Barrier.value_and_gradient`` call, each run at its own believed centre), the obstacle rows, the
input bounds and the gradients are one set of array operations (``mpc_model.step_terms`` with
B = N, the same function the single MPC calls with B = 1). Each run then keeps its own MPC
copy, whose hard QP, soft fallback, warm starts and ``stats`` are exactly the single
controller's (``MPC.load_qp``, ``MPC.finish_qp``); a run whose unconstrained optimum is
feasible takes it without a solver, as the single one does (``MPC.accept_unconstrained``).
The results equal the single controller's to the solver tolerance (the batched matrix
products sum in another order; ProxQP stops at
eps_abs = 1e-7, so rounding-level differences move its iterates by about that much: measured
up to 2.4e-7 rad/s in the commands, less than two single runs of one seed differ). Each run's
diagnostics (``safety_active``, ``mpc_qp``) are its own MPC's (``MPC.diagnose``).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from controllers.base import ControllerContext
from controllers.batched import BatchPolicy
from controllers.mpc.model import Design, StepTerms, advance_servo, start_state, step_terms
from controllers.mpc.unconstrained import unconstrained_plans
from testbed.arm.kinematics import Barrier
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError


class RunMPC(Protocol):
    """What the batch uses of one run's :class:`controllers.mpc.controller.MPC`."""

    @property
    def name(self) -> str: ...  # noqa: D102

    @property
    def diagnostics(self) -> tuple[str, ...]: ...  # noqa: D102

    @property
    def safety_kind(self) -> str: ...  # noqa: D102

    @property
    def command_level(self) -> CommandLevel: ...  # noqa: D102

    @property
    def design(self) -> Design: ...  # noqa: D102

    @property
    def qp(self) -> Any: ...  # noqa: D102

    @property
    def stats(self) -> dict[str, Any]: ...  # noqa: D102

    def reset(self, context: ControllerContext) -> None: ...  # noqa: D102

    def load_qp(self, terms: StepTerms, i: int) -> None: ...  # noqa: D102

    def accept_unconstrained(self, plan: Array) -> Array: ...  # noqa: D102

    def finish_qp(self, terms: StepTerms, i: int, qdot: Array) -> Array: ...  # noqa: D102

    def diagnose(self, out: Array) -> None: ...  # noqa: D102


def stacked_barrier(barriers: Sequence[Barrier], n_p: int) -> Barrier:
    """One barrier for the (B Np, 3) points of B runs: centre columns repeated Np times each.

    Raises
    ------
    ControllerError
        If the runs' barriers differ in radius or safety distance (only the centre may).

    """
    first = barriers[0]
    if any((b.radius, b.safety_distance) != (first.radius, first.safety_distance)
           for b in barriers):
        raise ControllerError("batched MPC: the runs' obstacles differ in radius or distance")
    centres = np.repeat(np.array([b.centre for b in barriers], dtype=float), n_p, axis=0)
    cols: Any = (centres[:, 0], centres[:, 1])  # arrays broadcast in Barrier's one formula
    return Barrier(centre=cols, radius=first.radius, safety_distance=first.safety_distance)


class BatchedMPC(BatchPolicy):
    """N copies of one MPC design stepped together.

    Parameters
    ----------
    template : MPC
        The controller (copied per run, never stepped itself).
    n : int
        Number of runs.
    nthread : int
        Unused: the N solves run on the calling thread (see ``docs/baselines.md``).

    Attributes
    ----------
    cpu_s : array (N,)
        Per run: its own QP time plus an equal share of the array operations [s].

    """

    def __init__(self, template: RunMPC, n: int, nthread: int = 0) -> None:
        self.name, self.command_level = template.name, template.command_level
        self._template, self._n = copy.deepcopy(template), int(n)
        self._runs: list[RunMPC] = []
        self._cpu = self.cpu_s = np.zeros(self._n)
        self.diagnostics, self.safety_kind = template.diagnostics, template.safety_kind
        self._flags = np.zeros((self._n, len(self.diagnostics)), dtype=bool)
        self._rows = list(self._flags)  # run i's row, made once

    @property
    def stats(self) -> list[dict[str, Any]]:
        """Each run's solver counts (``MPC.stats``: solved, fallbacks, iterations)."""
        return [run.stats for run in self._runs]

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        super().reset(contexts)
        if len(contexts) != self._n:
            raise ControllerError(f"batched MPC built for {self._n} runs, got {len(contexts)}")
        self._runs = [copy.deepcopy(self._template) for _ in contexts]
        for run, ctx in zip(self._runs, contexts, strict=True):
            run.reset(ctx)  # its own QPs, preconditioned at its own obstacle
        d = self._design = self._runs[0].design
        for run in self._runs[1:]:
            if not (np.array_equal(run.design.dev, d.dev)
                    and np.array_equal(run.design.vlim, d.vlim)
                    and np.array_equal(run.design.ref_q, d.ref_q)):
                raise ControllerError("batched MPC: the runs differ in limits or reference")
        self._barrier = stacked_barrier([ctx.barrier for ctx in contexts], d.n_p)
        self._x_s, self._u_prev = np.zeros((self._n, 3)), np.zeros((self._n, 3))
        self._plan = np.zeros((self._n, 3 * d.n_c))

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        clock, cpu, d = time.perf_counter, self._cpu, self._design
        start = clock()
        q, qdot = meas[:, :3], meas[:, 3:]
        if k == 0:
            self._x_s, self._u_prev, self._plan = start_state(d, qdot)
        terms = step_terms(d, self._barrier, k, self._x_s, q, qdot, self._plan, self._u_prev)
        plans, feasible = unconstrained_plans(d, terms)
        shared = clock() - start
        for i, run in enumerate(self._runs):
            t0 = clock()
            if feasible[i]:
                self._plan[i] = run.accept_unconstrained(plans[i])
            else:
                run.load_qp(terms, i)
                run.qp.solve()
                self._plan[i] = run.finish_qp(terms, i, qdot[i])
            cpu[i] = clock() - t0
        t0 = clock()
        u0 = self._plan[:, :3]
        self._x_s = advance_servo(d, self._x_s, u0)
        self._u_prev = u0.copy()
        cpu += (shared + clock() - t0) / self._n
        return self._u_prev

    def diagnose(self, out: Array) -> None:
        """Each run's ``safety_active`` and ``mpc_qp`` of the last step, (N, 2)."""
        for run, row in zip(self._runs, self._rows, strict=True):
            run.diagnose(row)
        out[:] = self._flags
