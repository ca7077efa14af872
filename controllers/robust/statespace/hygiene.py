"""State-space hygiene for the robust-control toolkit.

Every SLICOT call in :mod:`controllers.robust` goes through the validators first
(:mod:`controllers.robust.statespace.checks`, re-exported here): slycot aborts the whole Python
process on a SLICOT *parameter* error (``XERBLA``), so shapes, finiteness and argument ranges are
checked in Python before any call. Arithmetic failures (``info > 0``) come back as slycot
exceptions and are wrapped in :class:`~controllers.robust.errors.SynthesisError` by the callers.

Functions
---------
``validate_ss``       shapes and finiteness of ``(A, B, C, D)``.
``balance_minimize``  minimal realization (``tb01pd``), balancing (``tb01id``) and optional
                      residualization of badly-scaled fast stable modes.
``is_stable``         strict stability, continuous or discrete time.
``hinf_norm``         H-infinity norm by ``ab13dd`` (continuous and discrete).
``balred``            balanced truncation (``ab09ad`` stable, ``ab09md`` unstable) or
                      singular-perturbation approximation (``ab09nd``).
"""

from __future__ import annotations

from typing import Literal

import control
import numpy as np
import scipy.linalg as sla
import slycot

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.statespace.checks import (
    is_discrete,
    is_stable,
    poles,
    same_time,
    validate_ss,
)

__all__ = [
    "balance_minimize",
    "balred",
    "hinf_norm",
    "is_discrete",
    "is_stable",
    "poles",
    "validate_ss",
]

_DEFAULT_MINREAL_TOL = 0.0  # SLICOT default: n*n*eps relative to the norm of [A B; C 0]
_DEFAULT_HINF_TOL = 1e-10


def _residualize_fast(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, cutoff: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Residualize stable modes with ``|lambda| > cutoff`` (DC gain preserved)."""
    n = a.shape[0]
    eig = sla.eigvals(a)
    fast = (np.abs(eig) > cutoff) & (eig.real < 0)
    nf = int(np.count_nonzero(fast))
    if nf == 0:
        return a, b, c, d
    if nf == n:
        return np.zeros((0, 0)), np.zeros((0, b.shape[1])), np.zeros((c.shape[0], 0)), (
            d - c @ np.linalg.solve(a, b)
        )
    # Real Schur form with the slow modes first, then decouple by a Sylvester equation.
    t, z, ns = sla.schur(a, output="real", sort=lambda x, y: abs(complex(x, y)) <= cutoff)
    if ns != n - nf:  # a complex pair straddles the cutoff: leave it alone
        return a, b, c, d
    t11, t12, t22 = t[:ns, :ns], t[:ns, ns:], t[ns:, ns:]
    x = sla.solve_sylvester(t11, -t22, -t12)  # T11 X - X T22 + T12 = 0
    bz, cz = z.T @ b, c @ z
    b1 = bz[:ns] - x @ bz[ns:]
    b2 = bz[ns:]
    c1 = cz[:, :ns]
    c2 = cz[:, :ns] @ x + cz[:, ns:]
    d_new = d - c2 @ np.linalg.solve(t22, b2)
    return t11, b1, c1, d_new


def balance_minimize(
    sys: control.StateSpace,
    *,
    tol: float = _DEFAULT_MINREAL_TOL,
    fast_cutoff: float | None = None,
) -> control.StateSpace:
    """Minimal, balanced realization of ``sys``.

    Steps: ``tb01id`` diagonal balancing of ``[[A, B], [C, 0]]``; optionally
    residualization of stable modes faster than ``fast_cutoff`` (continuous time only,
    the DC gain is kept); ``tb01pd`` removal of uncontrollable and unobservable modes;
    a final ``tb01id`` pass.

    Parameters
    ----------
    sys : control.StateSpace
        System to clean up (continuous or discrete).
    tol : float
        Rank tolerance of ``tb01pd``, relative to the norm of the system matrix; 0 selects
        SLICOT's default ``n*n*eps``. Large values remove real modes of badly scaled
        systems, so residualize fast modes (``fast_cutoff``) rather than raising ``tol``.
    fast_cutoff : float or None
        Modulus [rad/s] above which stable poles are treated as numerical artifacts of a
        badly scaled synthesis and residualized. None keeps every mode.

    Returns
    -------
    control.StateSpace
        Equivalent (up to the residualized fast modes) minimal realization.

    """
    a, b, c, d = validate_ss(sys)
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if n == 0 or m == 0 or p == 0:
        if n and (m == 0 or p == 0):  # no input or no output: nothing is minimal
            a, b, c = np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0))
        return same_time(sys, a, b, c, d)
    a, b, c = _tb01id(a, b, c)
    if fast_cutoff is not None and not is_discrete(sys):
        a, b, c, d = _residualize_fast(a, b, c, d, float(fast_cutoff))
        n = a.shape[0]
    if n > 0:
        q = max(m, p)
        bp = np.zeros((n, q), order="F")
        bp[:, :m] = b
        cp = np.zeros((q, n), order="F")
        cp[:p] = c
        ar, br, cr, nr = slycot.tb01pd(
            n, m, p, np.asfortranarray(a), bp, cp, job="M", equil="N", tol=tol
        )
        a = np.array(ar[:nr, :nr])
        b = np.array(br[:nr, :m])
        c = np.array(cr[:p, :nr])
    if a.shape[0] > 0:
        a, b, c = _tb01id(a, b, c)
    return same_time(sys, a, b, c, d)


def _tb01id(
    a: FloatArray, b: FloatArray, c: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Balance ``[[A, B], [C, 0]]`` with ``tb01id`` (requires n, m, p > 0)."""
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if n == 0 or m == 0 or p == 0:
        return a, b, c
    _, a2, b2, c2, _ = slycot.tb01id(
        n, m, p, 10.0, np.asfortranarray(a), np.asfortranarray(b), np.asfortranarray(c),
        job="A",
    )
    return np.array(a2), np.array(b2), np.array(c2)


def hinf_norm(
    sys: control.StateSpace, *, tol: float = _DEFAULT_HINF_TOL
) -> tuple[float, float]:
    """H-infinity norm and peak frequency by ``ab13dd``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous or discrete system.
    tol : float
        Relative accuracy of ``ab13dd``, ``0 <= tol < 1``.

    Returns
    -------
    norm : float
        ``sup_w sigma_max(G(jw))``; ``inf`` for an unstable system (the H-inf norm is only
        defined for stable systems; the L-inf norm of an unstable one is not what a
        closed-loop check wants).
    fpeak : float
        Peak frequency: [rad/s] in continuous time and for discrete systems with a
        numeric ``dt``; [rad/sample] when ``dt`` is True.

    """
    if not 0.0 <= tol < 1.0:
        raise RobustControlError(f"hinf_norm: tol must satisfy 0 <= tol < 1, got {tol}")
    a, b, c, d = validate_ss(sys)
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if m == 0 or p == 0:
        return 0.0, 0.0
    if n == 0:
        return float(np.linalg.norm(d, 2)), 0.0
    if not is_stable(sys):
        return float("inf"), float("nan")
    dico = "D" if is_discrete(sys) else "C"
    e = np.eye(n, order="F")
    try:
        gpeak, fpeak = slycot.ab13dd(dico, "I", "S", "D", n, m, p, a, e, b, c, d, tol)
    except slycot.exceptions.SlycotError as exc:
        raise SynthesisError(f"hinf_norm: ab13dd failed ({exc})") from exc
    if dico == "D" and sys.dt is not True:
        fpeak = fpeak / float(sys.dt)
    return float(gpeak), float(fpeak)


def balred(
    sys: control.StateSpace,
    order: int,
    *,
    method: Literal["truncate", "spa"] = "truncate",
) -> control.StateSpace:
    """Reduce ``sys`` to ``order`` states by balanced truncation.

    Stable systems use ``ab09ad``; systems with unstable poles use ``ab09md``, which
    keeps the unstable part and truncates the stable part. ``method="spa"`` uses the
    singular-perturbation approximation ``ab09nd`` (matches the DC gain).

    Parameters
    ----------
    sys : control.StateSpace
        System to reduce.
    order : int
        Desired order, ``0 <= order <= n``. The result can be larger when the unstable
        part alone has more states, or smaller when the system is not minimal.
    method : {"truncate", "spa"}
        Balanced truncation or singular-perturbation approximation.

    Returns
    -------
    control.StateSpace
        Reduced system with the time base of ``sys``.

    """
    a, b, c, d = validate_ss(sys)
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if not isinstance(order, int | np.integer) or not 0 <= int(order) <= n:
        raise RobustControlError(f"balred: order must be an int in [0, {n}], got {order!r}")
    if method not in ("truncate", "spa"):
        raise RobustControlError(f"balred: method must be 'truncate' or 'spa', got {method!r}")
    if n == 0 or int(order) == n or m == 0 or p == 0:
        return same_time(sys, a, b, c, d)
    dico = "D" if is_discrete(sys) else "C"
    alpha = 1.0 if dico == "D" else 0.0
    try:
        if method == "spa":
            nr, ar, br, cr, dr, _, _ = slycot.ab09nd(
                dico, "B", "N", n, m, p, a, b, c, d, alpha=alpha, nr=int(order)
            )
            d = np.array(dr)
        elif is_stable(sys):
            nr, ar, br, cr, _ = slycot.ab09ad(dico, "B", "N", n, m, p, a, b, c, nr=int(order))
        else:
            nr, ar, br, cr, _, _ = slycot.ab09md(
                dico, "B", "N", n, m, p, a, b, c, alpha=alpha, nr=int(order)
            )
    except slycot.exceptions.SlycotError as exc:
        raise SynthesisError(f"balred: SLICOT model reduction failed ({exc})") from exc
    return same_time(sys, ar[:nr, :nr], br[:nr, :m], cr[:p, :nr], d)
