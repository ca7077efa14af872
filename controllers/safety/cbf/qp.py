"""The CBF filter's QP through ``qpsolvers`` (ProxQP, dense, warm-started, duality gap checked).

:class:`controllers.safety.cbf.filter.CBFFilter` calls it when clip(u_nom) violates the half-space
and checks its answer against the exact projection
(:func:`controllers.safety.cbf.filter.project_halfspace_box`).
"""

from __future__ import annotations

import numpy as np
from qpsolvers import Problem, solve_problem

from testbed.arm.types import Array
from testbed.errors import FilterSolveError

#: ProxQP absolute accuracy used by the filter.
QP_EPS_ABS = 1e-9


def solve_filter_qp(
    u_nom: Array, a: Array, b: float, lo: Array, hi: Array, warm: Array | None = None
) -> tuple[Array, int]:
    """The filter QP through qpsolvers/ProxQP; returns (u [rad/s], iterations).

    Raises
    ------
    FilterSolveError
        If ProxQP reports no solution (status and problem data in the message).

    """
    problem = Problem(np.eye(3), -u_nom, -a.reshape(1, 3), np.array([-b]), lb=lo, ub=hi)
    solution = solve_problem(
        problem, solver="proxqp", initvals=warm, backend="dense", eps_abs=QP_EPS_ABS,
        eps_rel=0.0, check_duality_gap=True, eps_duality_gap_abs=QP_EPS_ABS,
        eps_duality_gap_rel=0.0,
    )
    info = solution.extras.get("info")
    iterations = int(info.iter) if info is not None else 0
    if not solution.found or solution.x is None:
        status = info.status if info is not None else "unknown"
        raise FilterSolveError(
            f"ProxQP did not solve the CBF filter QP (status {status}): u_nom={u_nom}, "
            f"a={a}, b={b}, lo={lo}, hi={hi}"
        )
    return np.asarray(solution.x, dtype=float), iterations
