"""CBF-QP safety filter for velocity-level controllers: the cascaded ``mu_cbf`` baseline.

With the servo closed the outer loop is qdot ~= u, so hdot = grad h(q) . u, and the filter solves

    u* = argmin ||u - u_nom||^2   s.t.   a . u >= b,   lo <= u <= hi,
    a = grad h(q) [m/rad],   b = -gamma (h(q) - d_m) [m/s],

i.e. grad h . u >= -alpha(h) + margin with alpha(h) = gamma h and margin = gamma d_m: nominally
h >= d_m is forward invariant, and d_m covers the obstacle-localization error (docs/baselines.md).
The box is the servo command range, optionally intersected with the torque-deviation box
qdot +- tau_max / kv (``torque_aware``).

Solving and checking. When clip(u_nom) already satisfies the half-space, it *is* the minimizer
(KKT with a zero multiplier: the box projection is separable) and is returned without a solver
call. Otherwise the QP goes through ``qpsolvers`` (backend ``proxqp``, dense, warm-started, the
duality-gap check on) and its answer is compared with :func:`project_halfspace_box`, the exact
projection; a disagreement beyond ``tol`` is counted and the exact answer is used. If the
half-space misses the box the problem is infeasible: that is counted and the box point that
maximizes a . u is returned (the limit of the exact-penalty problem as the penalty grows).

Diagnostics. The filter reports ``safety_active`` (:mod:`controllers.base`): the steps it
counts in ``FilterStats.active``, where the half-space binds (lam > 0, infeasible ones
included) and the command was moved onto it; clipping to the box alone is not counted.

Batched. :meth:`CBFFilter.batched` runs N filters in lockstep
(:class:`controllers.safety.cbf.batched.BatchedCBF`) with the exact projection only, no QP; the
verified QP path stays this single filter's (and is the tests' oracle).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from controllers.base import SAFETY_ACTIVE, Controller, ControllerContext, Observation
from controllers.batched import BatchPolicy, LoopedPolicy, batched_policy, copies
from controllers.safety.antiwindup import AntiWindup, ModelRecovery, check_scheme
from controllers.safety.cbf.batched import CBF_SAFETY_KIND, BatchedCBF, command_box
from controllers.safety.cbf.qp import solve_filter_qp
from testbed.arm.kinematics import Barrier
from testbed.arm.types import Array
from testbed.errors import ControllerError, FilterSolveError

#: Class-K gain of alpha(h) = gamma h [1/s]: a 50 ms e-folding of h towards the boundary.
DEFAULT_GAMMA_CBF = 20.0
#: Distance buffer d_m [m]: 2 sigma of the `paper` scenario's 5 mm per-axis obstacle error.
DEFAULT_DISTANCE_MARGIN = 0.01
#: Largest accepted |u_qp - u_exact|_inf before a disagreement is counted [rad/s].
DEFAULT_TOLERANCE = 1e-6


class Projection(NamedTuple):
    """Exact projection onto {a . u >= b} intersected with a box.

    Attributes
    ----------
    u : array (3,)
        Minimizer [rad/s]; for an infeasible problem the box point maximizing a . u.
    multiplier : float
        KKT multiplier of the half-space constraint, >= 0 (inf when infeasible).
    feasible : bool
        Whether the half-space meets the box.

    """

    u: Array
    multiplier: float
    feasible: bool


def project_halfspace_box(u_nom: Array, a: Array, b: float, lo: Array, hi: Array) -> Projection:
    """Exact Euclidean projection of ``u_nom`` onto {u : a . u >= b, lo <= u <= hi}.

    The KKT conditions give u(lam) = clip(u_nom + lam a, lo, hi) with lam >= 0, and
    phi(lam) = a . u(lam) is continuous, non-decreasing and piecewise linear, with breakpoints
    where a component meets a bound. The root phi(lam) = b is found exactly by evaluating phi at
    the sorted breakpoints and interpolating linearly inside the bracketing segment.
    """
    u_nom, a = np.asarray(u_nom, dtype=float), np.asarray(a, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    u0 = np.clip(u_nom, lo, hi)
    if a @ u0 >= b:
        return Projection(u0, 0.0, True)
    best = np.where(a > 0, hi, np.where(a < 0, lo, u0))
    if a @ best < b:
        return Projection(best, math.inf, False)
    nz = a != 0
    breaks = np.concatenate([(lo[nz] - u_nom[nz]) / a[nz], (hi[nz] - u_nom[nz]) / a[nz]])
    breaks = np.unique(breaks[breaks > 0])
    lam_lo, phi_lo = 0.0, float(a @ u0)
    for lam in breaks:
        phi = float(a @ np.clip(u_nom + lam * a, lo, hi))
        if phi >= b:
            lam_star = lam_lo + (lam - lam_lo) * (b - phi_lo) / (phi - phi_lo)
            return Projection(np.clip(u_nom + lam_star * a, lo, hi), float(lam_star), True)
        lam_lo, phi_lo = float(lam), phi
    raise FilterSolveError(  # unreachable: phi(max breakpoint) = a . best >= b
        f"projection root not bracketed: a={a}, b={b}, lo={lo}, hi={hi}, u_nom={u_nom}"
    )


@dataclass
class FilterStats:
    """Counters of one run of the filter (reset with the controller).

    ``active``: steps where the half-space constraint binds (lam > 0); ``qp_solves``: qpsolvers
    calls; ``qp_failures``: calls with no solution (exact answer used); ``disagreements``: QP
    answers farther than ``tol`` from the exact projection; ``infeasible``: half-space and box
    do not intersect (fallback used); ``correction_*``: ||u - u_nom||_2 [rad/s].
    """

    steps: int = 0
    active: int = 0
    qp_solves: int = 0
    qp_failures: int = 0
    qp_iterations: int = 0
    disagreements: int = 0
    max_disagreement: float = 0.0
    infeasible: int = 0
    correction_sum: float = 0.0
    correction_max: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """Counters plus derived rates (JSON-ready)."""
        out: dict[str, Any] = asdict(self)
        out["active_fraction"] = self.active / self.steps if self.steps else 0.0
        out["correction_mean"] = self.correction_sum / self.steps if self.steps else 0.0
        out["iterations_mean"] = self.qp_iterations / self.qp_solves if self.qp_solves else 0.0
        return out


class CBFFilter(Controller):
    """A velocity-level controller followed by the CBF-QP safety filter.

    Parameters
    ----------
    nominal : Controller
        Velocity-level nominal controller (``mu``, ``pd``, ...).
    gamma : float
        alpha(h) = gamma h [1/s].
    distance_margin : float
        d_m >= 0 [m]; the constraint's margin is gamma d_m [m/s].
    always_solve : bool
        Call the QP on every step, also when clip(u_nom) is feasible (verification mode).
    torque_aware : bool
        Intersect the box with qdot +- tau_max / kv, the servo's unsaturated range.
    tol : float
        Disagreement tolerance between QP and exact projection [rad/s].
    anti_windup : {"none", "back_calculation", "model_recovery"}
        What the nominal is told about the filtered command (:mod:`controllers.safety.antiwindup`;
        ``mu_cbf_aw``: model recovery).
    name : str, optional
        Controller name (default ``NOMINAL_cbf``).

    """

    command_level = "velocity"
    diagnostics = (SAFETY_ACTIVE,)
    safety_kind = CBF_SAFETY_KIND

    def __init__(
        self,
        nominal: Controller,
        *,
        gamma: float = DEFAULT_GAMMA_CBF,
        distance_margin: float = DEFAULT_DISTANCE_MARGIN,
        always_solve: bool = False,
        torque_aware: bool = False,
        tol: float = DEFAULT_TOLERANCE,
        anti_windup: AntiWindup = "none",
        name: str | None = None,
    ) -> None:
        if nominal.command_level != "velocity":
            raise ControllerError(
                f"CBFFilter needs a velocity-level nominal controller, {nominal.name!r} is "
                f"{nominal.command_level!r}"
            )
        for value, label in ((gamma, "gamma"), (tol, "tol")):
            if not (np.isfinite(value) and value > 0):
                raise ControllerError(f"{label} must be positive and finite, got {value!r}")
        gain = check_scheme(anti_windup, nominal)
        if not (np.isfinite(distance_margin) and distance_margin >= 0):
            raise ControllerError(f"distance_margin must be >= 0 [m], got {distance_margin!r}")
        self.nominal = nominal
        self.gamma, self.distance_margin, self.tol = float(gamma), float(distance_margin), tol
        self.always_solve, self.torque_aware = always_solve, torque_aware
        self.anti_windup = anti_windup
        self._recovery = None if gain is None else ModelRecovery(gain)
        self.name = name or f"{nominal.name}_cbf"
        self.stats = FilterStats()
        self.active = False  # the constraint bound on the last step
        self._barrier: Barrier | None = None
        self._lo = self._hi = self._dev = np.zeros(3)
        self._warm: Array | None = None

    def reset(self, context: ControllerContext) -> None:
        """Reset the nominal controller and the counters; keep the believed barrier."""
        self.nominal.reset(context)
        self._barrier = context.barrier
        vlim = np.asarray(context.velocity_limits, dtype=float)
        self._lo, self._hi = -vlim, vlim.copy()
        self._dev = np.asarray(context.torque_limits, dtype=float) / context.nominal.servo_gain
        self.stats = FilterStats()
        self.active = False
        self._warm = None
        if self._recovery is not None:
            self._recovery.reset(context.dt)

    def box(self, qdot: Array) -> tuple[Array, Array]:
        """Bounds (lo, hi) on u [rad/s] at measured velocity ``qdot``."""
        return command_box(self._lo, self._hi, qdot, self._dev, self.torque_aware)

    def filter(self, u_nom: Array, q: Array, qdot: Array) -> Array:
        """Safe command for the nominal command ``u_nom`` at measured (q, qdot) [rad/s]."""
        if self._barrier is None:
            raise ControllerError(f"{self.name}.step called before reset")
        st = self.stats
        st.steps += 1
        h, a = self._barrier.value_and_gradient(q)
        b = -self.gamma * (h - self.distance_margin)
        lo, hi = self.box(qdot)
        u = np.clip(u_nom, lo, hi)
        if not self.always_solve and a @ u >= b:
            self._warm = None
            self.active = False
            self._record(u, u_nom)
            return u
        exact = project_halfspace_box(u_nom, a, b, lo, hi)
        if not exact.feasible:
            st.infeasible += 1
            u = exact.u
        else:
            try:
                u_qp, iters = solve_filter_qp(u_nom, a, b, lo, hi, self._warm)
                st.qp_iterations += iters
                gap = float(np.max(np.abs(u_qp - exact.u)))
                st.max_disagreement = max(st.max_disagreement, gap)
                if gap > self.tol:
                    st.disagreements += 1
                    u_qp = exact.u
                u = u_qp
            except FilterSolveError:
                st.qp_failures += 1
                u = exact.u
            finally:
                st.qp_solves += 1
        self.active = exact.multiplier > 0
        st.active += self.active
        self._record(u, u_nom)
        self._warm = u
        return u

    def _record(self, u: Array, u_nom: Array) -> None:
        d = u - u_nom
        corr = math.sqrt(float(d @ d))
        self.stats.correction_sum += corr
        self.stats.correction_max = max(self.stats.correction_max, corr)

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step: the constraint bound (out (1,))."""
        out[0] = self.active

    def step(self, obs: Observation) -> Array:
        """Filtered velocity command [rad/s] (told to the nominal with anti-windup)."""
        rec = self._recovery
        if rec is None:
            u = self.filter(np.array(self.nominal.step(obs), dtype=float), obs.q, obs.qdot)
            if self.anti_windup == "back_calculation":
                self.nominal.back_calculate(u)  # type: ignore[attr-defined]
            return u
        u_c = np.array(self.nominal.step(rec.observed(obs)), dtype=float)
        u = self.filter(rec.command(u_c), obs.q, obs.qdot)
        rec.advance(u, u_c)
        return u

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """N filters in lockstep: the nominal's own batched policy + the exact projection.

        :class:`~controllers.safety.cbf.batched.BatchedCBF` never calls the QP (within ``tol`` of
        this filter); ``always_solve``, or anti-windup without a batched ``back_calculate``, loops.
        """
        nominal = None if self.always_solve else batched_policy(self.nominal, n, nthread=nthread)
        if nominal is None or (self.anti_windup == "back_calculation"
                               and not hasattr(nominal, "back_calculate")):
            return LoopedPolicy([copies(self)() for _ in range(n)])
        return BatchedCBF(nominal, n, gamma=self.gamma, distance_margin=self.distance_margin,
                          torque_aware=self.torque_aware, anti_windup=self.anti_windup,
                          recovery_gain=None if self._recovery is None else self._recovery.gain,
                          name=self.name)
