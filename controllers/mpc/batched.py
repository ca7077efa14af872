"""N linear MPCs in lockstep: the QP data of all runs at once, then their QPs solved together.

:class:`BatchedMPC` is the vectorized form of :class:`controllers.mpc.controller.MPC`
(``MPC.batched``). Per step, the predictions, the barrier linearization of all N Np points (one
``Barrier.value_and_gradient`` call, each run at its own believed centre), the obstacle rows, the
input bounds and the gradients are one set of array operations (``mpc_model.step_terms`` with
B = N, the same function the single MPC calls with B = 1). A run whose unconstrained optimum is
feasible takes it without a solver, as the single one does. The hard QPs of the other runs are
solved together (:mod:`controllers.mpc.active_set`: a dual active-set method vectorized over the
runs, the Hessian shared and factored once, each run warm-started at its own working set of the
step before, an exact polish and a KKT check at the end). A run it does not converge on goes to
its own MPC's ProxQP (``MPC.load_qp``, ``MPC.finish_qp``: the single controller's path, soft QP
and shifted plan included); a QP it certifies infeasible goes straight to that MPC's fallbacks
(``MPC.fail_hard``), where ProxQP would have failed too.

The batched solver's plans are exact to rounding (every row to ``PRIMAL_TOL`` = 1e-9, the
multipliers' signs to 1e-9); ProxQP stops at eps_abs = 1e-7 on the rows, which on the MPC's
near-parallel obstacle rows leaves its plans up to ~3e-4 rad/s from the exact one (measured on
71 603 QPs of `paper`; their u_0 much closer). So the batch equals the single controller to
ProxQP's tolerance, not bit for bit (``tests/controllers/mpc/test_mpc_batched.py`` states by how
much). Each run's diagnostics (``safety_active``: an obstacle multiplier above
``model.ACTIVE_DUAL_TOL``; ``mpc_qp``) are its own; :attr:`BatchedMPC.stats` counts, per run,
the single MPC's keys plus ``batched_qp`` (hard QPs the batch solved), ``batched_infeasible``
(certified infeasible, to the fallbacks) and ``proxqp_fallback`` (handed to ProxQP).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from controllers.base import ControllerContext
from controllers.batched import BatchPolicy
from controllers.mpc.active_set import CONVERGED, INFEASIBLE
from controllers.mpc.hard_qps import BatchCounts, BatchQPs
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

    @property
    def duals(self) -> Array: ...  # noqa: D102

    @property
    def obstacle_active(self) -> bool: ...  # noqa: D102

    def reset(self, context: ControllerContext) -> None: ...  # noqa: D102

    def load_rows(self, terms: StepTerms, i: int) -> None: ...  # noqa: D102

    def load_qp(self, terms: StepTerms, i: int,  # noqa: D102
                duals: Array | None = None) -> None: ...

    def finish_qp(self, terms: StepTerms, i: int, qdot: Array) -> Array: ...  # noqa: D102

    def fail_hard(self, terms: StepTerms, i: int, qdot: Array,  # noqa: D102
                  status: str) -> Array: ...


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
        Unused: the solves run on the calling thread (see ``docs/baselines.md``).

    Attributes
    ----------
    cpu_s : array (N,)
        Per run: an equal share of the array operations, of the batched solve among the runs
        that had a QP, and its own ProxQP time [s].

    """

    def __init__(self, template: RunMPC, n: int, nthread: int = 0) -> None:
        self.name, self.command_level = template.name, template.command_level
        self._template, self._n = copy.deepcopy(template), int(n)
        self._runs: list[RunMPC] = []
        self._cpu = self.cpu_s = np.zeros(self._n)
        self.diagnostics, self.safety_kind = template.diagnostics, template.safety_kind
        self._flags = np.zeros((self._n, len(self.diagnostics)), dtype=bool)
        self._counts = BatchCounts(self._n)

    @property
    def stats(self) -> list[dict[str, Any]]:
        """Each run's solver counts: ``MPC.stats``' keys over all its steps, plus the batch's."""
        return [self._counts.merged(i, run.stats) for i, run in enumerate(self._runs)]

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        super().reset(contexts)
        if len(contexts) != self._n:
            raise ControllerError(f"batched MPC built for {self._n} runs, got {len(contexts)}")
        self._runs = [copy.deepcopy(self._template) for _ in contexts]
        for run, ctx in zip(self._runs, contexts, strict=True):
            run.reset(ctx)  # its own QPs (the fallback), preconditioned at its own obstacle
        d = self._design = self._runs[0].design
        for run in self._runs[1:]:
            if not (np.array_equal(run.design.dev, d.dev)
                    and np.array_equal(run.design.vlim, d.vlim)
                    and np.array_equal(run.design.ref_q, d.ref_q)):
                raise ControllerError("batched MPC: the runs differ in limits or reference")
        self._barrier = stacked_barrier([ctx.barrier for ctx in contexts], d.n_p)
        self._x_s, self._u_prev = np.zeros((self._n, 3)), np.zeros((self._n, 3))
        self._plan = np.zeros((self._n, 3 * d.n_c))
        self._qps = BatchQPs(d, self._n)
        self._counts = BatchCounts(self._n)
        self._flags[:] = False

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        clock, cpu, d, flags = time.perf_counter, self._cpu, self._design, self._flags
        start = clock()
        q, qdot = meas[:, :3], meas[:, 3:]
        if k == 0:
            self._x_s, self._u_prev, self._plan = start_state(d, qdot)
        terms = step_terms(d, self._barrier, k, self._x_s, q, qdot, self._plan, self._u_prev)
        plans, feasible = unconstrained_plans(d, terms)
        self._plan[feasible] = plans[feasible]
        self._counts.unconstrained += feasible
        flags[feasible] = False
        self._qps.clear(feasible)
        cpu[:] = 0.0
        qp = np.flatnonzero(~feasible)
        if len(qp):
            t0 = clock()
            self._solve(qp, terms, qdot)
            cpu[qp] += (clock() - t0 - cpu[qp].sum()) / len(qp)  # the batch's share
        u0 = self._plan[:, :3]
        self._x_s = advance_servo(d, self._x_s, u0)
        self._u_prev = u0.copy()
        cpu += (clock() - start - cpu.sum()) / self._n
        return self._u_prev

    def _solve(self, qp: np.ndarray, terms: StepTerms, qdot: Array) -> None:
        """The hard QPs of runs ``qp``: together, then ProxQP or the fallbacks for the rest."""
        self._flags[qp, 1] = True
        sol = self._qps.solve(qp, terms)
        ok = sol.status == CONVERGED
        done = qp[ok]
        self._plan[done] = sol.x[ok]
        self._flags[done, 0] = self._qps.binds(done)
        self._counts.solved(qp, ok, sol.iterations)
        for i, status in zip(qp[~ok], sol.status[~ok], strict=True):
            t0 = time.perf_counter()
            self._plan[i] = self._one(int(i), int(status), terms, qdot[i])
            self._cpu[i] += time.perf_counter() - t0

    def _one(self, i: int, status: int, terms: StepTerms, qdot: Array) -> Array:
        """Run i's plan from its own MPC: ProxQP's, or the fallbacks' of an infeasible QP."""
        run = self._runs[i]
        if status == INFEASIBLE:
            run.load_rows(terms, i)
            plan = run.fail_hard(terms, i, qdot, "BATCHED_INFEASIBLE")
            self._counts.infeasible[i] += 1
        else:
            run.load_qp(terms, i, self._qps.z[i])
            run.qp.solve()
            plan = run.finish_qp(terms, i, qdot)
            self._qps.take(i, run.duals)
            self._counts.proxqp[i] += 1
        self._flags[i, 0] = run.obstacle_active
        return plan

    def diagnose(self, out: Array) -> None:
        """Each run's ``safety_active`` and ``mpc_qp`` of the last step, (N, 2)."""
        out[:] = self._flags
