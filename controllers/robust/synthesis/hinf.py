"""Verified H-infinity synthesis: bisection on gamma with SLICOT and a check of every candidate.

``control.hinfsyn`` returns whatever ``sb10ad`` reports; on open-loop-unstable plants that is
sometimes a destabilizing controller or a gamma below the true optimum. Here each candidate
controller from ``sb10fd`` (continuous) or ``sb10dd`` (discrete) is accepted only when

1. SLICOT succeeds and every reciprocal condition number exceeds ``rcond_min``;
2. the balanced, minimal controller makes the closed loop internally stable;
3. the closed-loop H-inf norm computed independently by ``ab13dd`` is at most
   ``gamma * (1 + norm_slack)``.

The infimum is bracketed by geometric bisection on those verified outcomes, and the returned
controller is designed at ``backoff`` times the smallest verified gamma, which keeps it away
from the ill-conditioned Riccati solutions at the optimum. See ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import control
import numpy as np
import slycot

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.statespace.hygiene import (
    balance_minimize,
    hinf_norm,
    is_discrete,
    validate_ss,
)
from controllers.robust.synthesis.preconditions import check_problem

_DEFAULT_TOL = 1e-3
_DEFAULT_BACKOFF = 1.02
_DEFAULT_RCOND_MIN = 1e-13
_DEFAULT_NORM_SLACK = 1e-4
_DEFAULT_MAX_EVALS = 80
_GAMMA_CEILING = 1e12


@dataclass(frozen=True)
class HinfAttempt:
    """One gamma tried by the bisection.

    Attributes
    ----------
    gamma : float
        Gamma passed to SLICOT.
    feasible : bool
        True when the candidate passed every check.
    achieved : float
        Closed-loop H-inf norm by ``ab13dd`` (nan when no controller came back).
    reason : str
        Why the candidate was rejected; empty when feasible.

    """

    gamma: float
    feasible: bool
    achieved: float
    reason: str


@dataclass(frozen=True)
class HinfResult:
    """Outcome of :func:`hinfsyn_verified`.

    Attributes
    ----------
    K : control.StateSpace
        Balanced, minimal controller, ``u = K y`` (positive feedback convention of SLICOT
        and ``control.hinfsyn``); same time base as the plant.
    gamma : float
        Achieved closed-loop H-inf norm ``||F_l(P, K)||_inf`` by ``ab13dd``.
    gamma_bisect : float
        Smallest gamma the bisection verified (an upper bound on the optimum within
        ``tol``); ``gamma <= backoff * gamma_bisect``.
    closed_loop : control.StateSpace
        ``F_l(P, K)``, internally stable.
    rcond : ndarray
        SLICOT reciprocal condition numbers of the returned design.
    log : tuple of HinfAttempt
        Every gamma tried, in order.

    """

    K: control.StateSpace
    gamma: float
    gamma_bisect: float
    closed_loop: control.StateSpace
    rcond: FloatArray
    log: tuple[HinfAttempt, ...] = field(repr=False)


@dataclass
class _Candidate:
    gamma: float
    K: control.StateSpace
    closed_loop: control.StateSpace
    achieved: float
    rcond: FloatArray


def _attempt(
    plant: control.StateSpace,
    mats: tuple[FloatArray, ...],
    nmeas: int,
    ncon: int,
    gamma: float,
    rcond_min: float,
    norm_slack: float,
    fast_cutoff: float | None,
) -> tuple[_Candidate | None, HinfAttempt]:
    """Synthesize at ``gamma`` and verify; return the candidate (or None) and the log entry."""
    a, b, c, d = mats
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    discrete = is_discrete(plant)
    try:
        if discrete:
            out = slycot.sb10dd(n, m, p, ncon, nmeas, gamma, a, b, c, d)
            ak, bk, ck, dk, rcond = out[1], out[2], out[3], out[4], out[7]
        else:
            ak, bk, ck, dk, rcond = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, a, b, c, d)
    except slycot.exceptions.SlycotError as exc:
        msg = str(exc).strip().splitlines()
        return None, HinfAttempt(gamma, False, math.nan, f"SLICOT: {msg[0] if msg else exc}")
    rcond = np.asarray(rcond, dtype=float)
    if not np.all(np.isfinite(ak)) or not np.all(np.isfinite(ck)):
        return None, HinfAttempt(gamma, False, math.nan, "SLICOT returned non-finite K")
    if np.min(rcond) < rcond_min:
        why = f"rcond {np.min(rcond):.2e} < {rcond_min:.0e}"
        return None, HinfAttempt(gamma, False, math.nan, why)
    k_raw = control.StateSpace(ak, bk, ck, dk, plant.dt) if discrete else control.StateSpace(
        ak, bk, ck, dk
    )
    tries: list[float | None] = [fast_cutoff, None] if fast_cutoff is not None else [None]
    reason = ""
    achieved = math.nan
    for cut in tries:
        k = balance_minimize(k_raw, fast_cutoff=cut)
        cl = plant.lft(k, nu=ncon, ny=nmeas)
        achieved, _ = hinf_norm(cl)  # inf when not internally stable
        if not math.isfinite(achieved):
            reason = "closed loop unstable"
        elif achieved > gamma * (1.0 + norm_slack):
            reason = f"achieved norm {achieved:.6g} > gamma"
        else:
            return _Candidate(gamma, k, cl, achieved, rcond), HinfAttempt(gamma, True, achieved, "")
        if cut is not None and k.nstates == balance_minimize(k_raw).nstates:
            break  # nothing was residualized: the untouched K would fail the same way
    return None, HinfAttempt(gamma, False, achieved, reason)


def hinfsyn_verified(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    gamma_max: float | None = None,
    gamma_min: float | None = None,
    tol: float = _DEFAULT_TOL,
    backoff: float = _DEFAULT_BACKOFF,
    rcond_min: float = _DEFAULT_RCOND_MIN,
    norm_slack: float = _DEFAULT_NORM_SLACK,
    fast_cutoff: float | None = None,
    max_evals: int = _DEFAULT_MAX_EVALS,
    raise_gamma: bool = True,
) -> HinfResult:
    """H-infinity synthesis by verified bisection on gamma.

    Long only because of its parameter docs (the body is 37 lines).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, inputs ``[w; u]``, outputs ``[z; y]``; the last ``ncon`` inputs
        are controls and the last ``nmeas`` outputs measurements. Continuous (``sb10fd``)
        or discrete with ``dt > 0`` (``sb10dd``).
    nmeas, ncon : int
        Number of measurements and of control inputs.
    gamma_max : float, optional
        First guess of a feasible gamma (default ``max(1, ||D||)``); raised by decades until
        a candidate verifies.
    gamma_min : float, optional
        First guess of an infeasible gamma (default ``gamma_max / 10``); lowered by decades
        while candidates verify. Good guesses only save SLICOT calls.
    tol : float
        Relative width of the final bracket, ``hi / lo - 1 <= tol``.
    backoff : float
        Final design at ``backoff * gamma_bisect``; 1.01-1.05 is sensible.
    rcond_min : float
        Smallest acceptable SLICOT reciprocal condition number.
    norm_slack : float
        Relative slack allowed between the ab13dd norm and gamma.
    fast_cutoff : float, optional
        Stable controller poles above this modulus [rad/s] are residualized (then
        re-verified); default ``1e6 * max(1, max |eig(A_P)|)``. Continuous time only.
    max_evals : int
        Budget of SLICOT calls.
    raise_gamma : bool
        Raise ``gamma_max`` by decades until a candidate verifies (False: fail at once when
        ``gamma_max`` does not verify, for callers that only want a gamma below it).

    Returns
    -------
    HinfResult
        Verified controller, achieved gamma, bracket and log.

    Raises
    ------
    RobustControlError
        Malformed plant or violated assumption (rank of D12/D21, stabilizability).
    SynthesisError
        No gamma in the tried range gave a verified controller.

    """
    a, b, c, d = validate_ss(P, "hinfsyn_verified: P")
    discrete = is_discrete(P)
    if P.dt is True:
        raise RobustControlError("hinfsyn_verified: discrete plants need a numeric dt > 0")
    check_problem(a, b, c, d, nmeas, ncon, discrete)
    if not 1.0 <= backoff <= 2.0 or not 0.0 < tol < 1.0:
        raise RobustControlError(
            f"hinfsyn_verified: need 1 <= backoff <= 2 and 0 < tol < 1, got {backoff}, {tol}"
        )
    plant = balance_minimize(P, fast_cutoff=None) if a.shape[0] else P
    if plant.nstates != a.shape[0]:  # hidden modes only matter if unstable: keep them
        plant = P
    mats = validate_ss(plant)
    if fast_cutoff is None and not discrete:
        rho = float(np.max(np.abs(np.linalg.eigvals(mats[0]))))
        fast_cutoff = 1e6 * max(1.0, rho)
    log: list[HinfAttempt] = []

    def run(g: float) -> _Candidate | None:
        if len(log) >= max_evals:
            raise SynthesisError(_context("evaluation budget exhausted", log))
        cand, entry = _attempt(plant, mats, nmeas, ncon, g, rcond_min, norm_slack, fast_cutoff)
        log.append(entry)
        return cand

    hi = float(gamma_max) if gamma_max is not None else max(1.0, float(np.linalg.norm(d, 2)))
    best, hi = _bisect(run, hi, gamma_min, tol, log, _GAMMA_CEILING if raise_gamma else hi)
    final = run(backoff * hi) if backoff > 1.0 else None
    chosen = final if final is not None else best
    return HinfResult(
        K=chosen.K,
        gamma=chosen.achieved,
        gamma_bisect=hi,
        closed_loop=chosen.closed_loop,
        rcond=chosen.rcond,
        log=tuple(log),
    )


def _bisect(run: Callable[[float], _Candidate | None], hi: float, gamma_min: float | None,
            tol: float, log: list[HinfAttempt], ceiling: float) -> tuple[_Candidate, float]:
    """Bracket the smallest verified gamma from ``hi`` and bisect it geometrically.

    Raises ``hi`` by decades (while below ``ceiling``) until a candidate verifies, lowers
    ``lo`` by decades while candidates verify, then bisects until ``hi / lo - 1 <= tol``.
    Returns the best verified candidate and ``hi``, the smallest verified gamma.
    """
    best = run(hi)
    while best is None and hi < ceiling:
        hi *= 10.0
        best = run(hi)
    if best is None:
        raise SynthesisError(_context("no feasible gamma", log))
    lo = min(float(gamma_min), hi) if gamma_min is not None else hi / 10.0
    while lo > 1e-10:
        cand = run(lo)
        if cand is None:
            break
        best, step = cand, hi / lo
        hi, lo = lo, lo / max(step, 10.0)
    while hi / max(lo, 1e-300) - 1.0 > tol:
        mid = math.sqrt(hi * lo)
        cand = run(mid)
        if cand is None:
            lo = mid
        else:
            best, hi = cand, mid
    return best, hi


def _context(what: str, log: list[HinfAttempt]) -> str:
    """Summarize the tried gammas for an error message."""
    if not log:
        return f"hinfsyn_verified: {what}"
    gammas = [e.gamma for e in log]
    reasons = sorted({e.reason for e in log if e.reason})
    return (
        f"hinfsyn_verified: {what}; tried {len(log)} gammas in "
        f"[{min(gammas):.4g}, {max(gammas):.4g}]; rejections: {'; '.join(reasons)}"
    )
