"""The CBF safety filter for N runs in lockstep: :class:`BatchedCBF` (``pd_cbf``, ``mu_cbf``).

The nominal controller runs as its own batched policy (``BatchedPD``, ``BatchedLTI``, or looped
copies) and the filter of :mod:`controllers.safety.cbf.filter` is applied to all N nominal commands
at once:

    u* = argmin ||u - u_nom||^2   s.t.   a . u >= b,   lo <= u <= hi,
    a = grad h(q) [m/rad],   b = -gamma (h(q) - d_m) [m/s],

with each run's own believed obstacle in h. The batched form solves it with the *exact*
projection only (:func:`project_halfspace_box_batch`, the vectorized
:func:`controllers.safety.cbf.filter.project_halfspace_box`); it never calls a QP solver. The single
filter returns the verified ProxQP answer when it agrees with the exact one within ``tol`` (1e-6
rad/s), so the two executors differ by at most that much per step. Each run's ``safety_active``
(:mod:`controllers.base`) is its step's count in ``stats["active"]``, as the single filter's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from controllers.base import SAFETY_ACTIVE, ControllerContext
from controllers.batched import BatchPolicy
from controllers.safety.antiwindup import AntiWindup, ModelRecovery, check_scheme
from testbed.arm.kinematics import Barrier
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: What a CBF filter's ``safety_active`` marks (single and batched).
CBF_SAFETY_KIND = "CBF constraint binding"


def _rowdot(x: Array, y: Array) -> Array:
    """Row-wise dot product of (M, k) arrays -> (M,)."""
    return np.einsum("ij,ij->i", x, y)


def project_halfspace_box_batch(
    u_nom: Array, a: Array, b: Array, lo: Array, hi: Array
) -> tuple[Array, Array, Array]:
    """Exact projections of N commands onto {u : a_i . u >= b_i, lo_i <= u <= hi_i}.

    Run by run the same algorithm as :func:`controllers.safety.cbf.filter.project_halfspace_box`:
    with u(lam) = clip(u_nom + lam a, lo, hi), phi(lam) = a . u(lam) is evaluated at every positive
    breakpoint of every run at once (sorted per run), and the root phi(lam) = b is interpolated
    linearly in the first segment whose end reaches b.

    Parameters
    ----------
    u_nom : array (N, 3)
        Nominal commands [rad/s].
    a : array (N, 3)
        Constraint normals grad h(q) [m/rad].
    b : array (N,)
        Constraint bounds [m/s].
    lo, hi : array (N, 3) or (3,)
        Box bounds [rad/s], lo <= hi.

    Returns
    -------
    u : array (N, 3)
        Minimizers [rad/s]; for an infeasible run the box point maximizing a . u.
    multiplier : array (N,)
        KKT multipliers of the half-space, >= 0 (inf where infeasible) [rad^2/(m s)].
    feasible : array of bool (N,)
        Whether the half-space meets the box.

    """
    u_nom, a = np.asarray(u_nom, dtype=float), np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    lo = np.broadcast_to(np.asarray(lo, dtype=float), u_nom.shape)
    hi = np.broadcast_to(np.asarray(hi, dtype=float), u_nom.shape)
    u = np.clip(u_nom, lo, hi)
    phi0 = _rowdot(a, u)
    multiplier, feasible = np.zeros(len(u)), np.ones(len(u), dtype=bool)
    need = np.flatnonzero(~(phi0 >= b))  # as the single code: NaN rows go on (and stay NaN)
    if need.size == 0:
        return u, multiplier, feasible
    an, un, ln, hn, bn = a[need], u_nom[need], lo[need], hi[need], b[need]
    best = np.where(an > 0, hn, np.where(an < 0, ln, u[need]))
    missed = _rowdot(an, best) < bn
    out = need[missed]
    u[out], multiplier[out], feasible[out] = best[missed], np.inf, False
    keep = ~missed
    if keep.any():
        u_k, lam_k = _bracket_root(un[keep], an[keep], bn[keep], ln[keep], hn[keep],
                                   phi0[need[keep]], best[keep])
        u[need[keep]], multiplier[need[keep]] = u_k, lam_k
    return u, multiplier, feasible


def _bracket_root(u_nom: Array, a: Array, b: Array, lo: Array, hi: Array, phi0: Array,
                  best: Array) -> tuple[Array, Array]:
    """Root of phi(lam) = b for M feasible runs with phi(0) = ``phi0`` < b; (u, lam)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        breaks = np.concatenate([(lo - u_nom) / a, (hi - u_nom) / a], axis=1)  # (M, 6)
    valid = (breaks > 0) & np.tile(a != 0, 2) & np.isfinite(breaks)
    breaks = np.sort(np.where(valid, breaks, np.inf), axis=1)
    valid = np.isfinite(breaks)
    lam = np.where(valid, breaks, 0.0)
    pts = np.clip(u_nom[:, None, :] + lam[:, :, None] * a[:, None, :], lo[:, None, :],
                  hi[:, None, :])
    phi = np.where(valid, np.einsum("mkj,mj->mk", pts, a), np.inf)
    reach = phi >= b[:, None]
    j = np.argmax(reach, axis=1)
    rows = np.arange(len(b))
    lam_hi, phi_hi = breaks[rows, j], phi[rows, j]
    lam_lo = np.where(j > 0, breaks[rows, j - 1], 0.0)
    phi_lo = np.where(j > 0, phi[rows, j - 1], phi0)
    with np.errstate(invalid="ignore"):
        lam_star = lam_lo + (lam_hi - lam_lo) * (b - phi_lo) / (phi_hi - phi_lo)
    u = np.clip(u_nom + lam_star[:, None] * a, lo, hi)
    # No finite breakpoint reaches b: only by rounding at phi(max) = a . best (where the single
    # code raises) or for NaN rows of a diverged run; the box corner ``best`` is the answer.
    lost = ~reach[rows, j] | ~valid[rows, j]
    if lost.any():
        u[lost] = best[lost]
        last = np.where(valid, breaks, 0.0).max(axis=1)
        lam_star[lost] = last[lost]
    return u, lam_star


def command_box(lo: Array, hi: Array, qdot: Array, dev: Array,
                torque_aware: bool) -> tuple[Array, Array]:
    """The filter's bounds (lo, hi) on u [rad/s]; never empty, broadcasts over runs.

    The servo range, intersected if ``torque_aware`` with the torque-deviation box
    qdot +- tau_max / kv (``dev`` = tau_max / kv).
    """
    if not torque_aware:
        return lo, hi
    low, high = np.maximum(lo, qdot - dev), np.minimum(hi, qdot + dev)
    return np.minimum(low, high), np.maximum(low, high)


class BatchedCBF(BatchPolicy):
    """A batched nominal policy followed by the CBF filter for N runs (exact projection only).

    Per-run statistics (the cheap part of :class:`controllers.safety.cbf.filter.FilterStats`) are in
    :attr:`stats`: ``active`` (steps with a positive multiplier, infeasible ones included, as
    the single filter counts), ``infeasible``, ``correction_sum`` and ``correction_max``
    (||u - u_nom||_2 [rad/s]); :meth:`run_stats` gives run i's as a dict.

    Parameters
    ----------
    nominal : BatchPolicy
        The nominal controller's own batched policy (velocity level).
    n : int
        Number of runs.
    gamma : float
        alpha(h) = gamma h [1/s].
    distance_margin : float
        d_m [m].
    torque_aware : bool
        Intersect the box with qdot +- tau_max / kv, per run.
    anti_windup : {"none", "back_calculation", "model_recovery"}
        As :class:`controllers.safety.cbf.filter.CBFFilter`'s: back-calculation hands the filtered
        commands to ``nominal.back_calculate(u)`` (N, 3) (``BatchedLTI``); model recovery keeps the
        runs' deviations xi (N, 3) (:mod:`controllers.safety.antiwindup`).
    recovery_gain : array (3, 3), optional
        K of model recovery (required with it).
    name : str
        Controller name.

    """

    command_level = "velocity"
    diagnostics = (SAFETY_ACTIVE,)
    safety_kind = CBF_SAFETY_KIND

    def __init__(self, nominal: BatchPolicy, n: int, *, gamma: float, distance_margin: float,
                 torque_aware: bool, name: str, anti_windup: AntiWindup = "none",
                 recovery_gain: Array | None = None) -> None:
        if anti_windup != "model_recovery":  # its gain comes from the single nominal
            check_scheme(anti_windup, nominal)
        if (anti_windup == "model_recovery") != (recovery_gain is not None):
            raise ControllerError("BatchedCBF: a recovery_gain goes with anti_windup="
                                  f"'model_recovery' and only with it (got {anti_windup!r})")
        self.nominal, self.name, self._n = nominal, name, n
        self.anti_windup = anti_windup
        self._recovery = None if recovery_gain is None else ModelRecovery(recovery_gain)
        self.gamma, self.distance_margin, self.torque_aware = gamma, distance_margin, torque_aware
        self._reset_stats()

    def _reset_stats(self) -> None:
        n = self._n
        self.steps = 0
        self.active = np.zeros(n, dtype=bool)  # the constraint bound on each run's last step
        self.stats: dict[str, Array] = {
            "active": np.zeros(n, dtype=np.int64), "infeasible": np.zeros(n, dtype=np.int64),
            "correction_sum": np.zeros(n), "correction_max": np.zeros(n),
        }

    def reset(self, contexts: Sequence[ControllerContext]) -> None:
        """Reset the nominal policy and the counters; stack the runs' believed barriers."""
        super().reset(contexts)
        self.nominal.reset(contexts)
        bars = [ctx.barrier for ctx in contexts]
        centre = (np.array([bar.centre[0] for bar in bars]),
                  np.array([bar.centre[1] for bar in bars]))
        # Barrier's formula broadcasts: array fields give each run its own h and gradient.
        self._barrier = Barrier(cast(Any, centre), cast(Any, np.array([x.radius for x in bars])),
                                cast(Any, np.array([x.safety_distance for x in bars])))
        vlim = np.array([ctx.velocity_limits for ctx in contexts], dtype=float)
        self._lo, self._hi = -vlim, vlim
        self._dev = np.array([np.asarray(ctx.torque_limits, dtype=float)
                              / ctx.nominal.servo_gain for ctx in contexts])
        self._reset_stats()
        if self._recovery is not None:
            self._recovery.reset(contexts[0].dt, len(contexts))

    def box(self, qdot: Array) -> tuple[Array, Array]:
        """Bounds (lo, hi) (N, 3) on u [rad/s] at measured velocities ``qdot`` (N, 3)."""
        return command_box(self._lo, self._hi, qdot, self._dev, self.torque_aware)

    def filter(self, u_nom: Array, q: Array, qdot: Array) -> Array:
        """Safe commands (N, 3) for nominal commands ``u_nom`` at measured (q, qdot) [rad/s]."""
        h, a = self._barrier.value_and_gradient(q)
        b = -self.gamma * (h - self.distance_margin)
        lo, hi = self.box(qdot)
        u, lam, feasible = project_halfspace_box_batch(u_nom, a, b, lo, hi)
        st = self.stats
        self.steps += 1
        np.greater(lam, 0, out=self.active)
        st["active"] += self.active
        st["infeasible"] += np.logical_not(feasible)
        d = u - u_nom
        corr = np.sqrt(_rowdot(d, d))
        st["correction_sum"] += corr
        np.maximum(st["correction_max"], corr, out=st["correction_max"])
        return u

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step: each run's constraint bound, (N, 1)."""
        out[:, 0] = self.active

    def step(self, k: int, meas: Array) -> Array:
        """Filtered velocity commands (N, 3) [rad/s] for measured states ``meas`` (N, 6)."""
        rec = self._recovery
        if rec is None:
            u = self.filter(np.array(self.nominal.step(k, meas), dtype=float), meas[:, :3],
                            meas[:, 3:])
            if self.anti_windup == "back_calculation":
                self.nominal.back_calculate(u)  # type: ignore[attr-defined]
            return u
        u_c = np.array(self.nominal.step(k, rec.observed_states(meas)), dtype=float)
        u = self.filter(rec.command(u_c), meas[:, :3], meas[:, 3:])
        rec.advance(u, u_c)
        return u

    def run_stats(self, i: int) -> dict[str, float | int]:
        """Run i's counters, keyed as ``FilterStats.as_dict`` (no QP keys)."""
        st, steps = self.stats, self.steps
        out: dict[str, float | int] = {"steps": steps, "active": int(st["active"][i]),
                                       "infeasible": int(st["infeasible"][i]),
                                       "correction_sum": float(st["correction_sum"][i]),
                                       "correction_max": float(st["correction_max"][i])}
        out["active_fraction"] = out["active"] / steps if steps else 0.0
        out["correction_mean"] = out["correction_sum"] / steps if steps else 0.0
        return out
