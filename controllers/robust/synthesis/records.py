"""Result records of :func:`controllers.robust.synthesis.musyn.musyn` and what the D-K loops share.

The records are re-exported by :mod:`controllers.robust.synthesis.musyn`; the loops share the
problem record, the best iterate, the progress table and the stopping test.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import control

from controllers.robust._types import FloatArray
from controllers.robust.mu.mussv import MuBounds
from controllers.robust.scalings.dscale import ChannelLayout
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["DKBest", "DKProblem", "MusynIteration", "MusynResult", "converged", "report"]

_LOG = logging.getLogger("controllers.robust.synthesis.musyn")
HEADER = (" Iter   K step   Peak mu  mu lower    D fit  D orders  fit err  K order  step"
          "  time [s]")


@dataclass(frozen=True)
class MusynIteration:
    """One D-K iteration (a row of the progress table).

    Attributes
    ----------
    iteration : int
        1-based index.
    gamma : float
        Achieved H-inf norm of the D-scaled closed loop (``ab13dd``), an upper bound on mu at
        every frequency for this controller.
    mu_upper, mu_lower : float
        Peaks over the grid of the mu upper and lower bounds of ``F_l(P, K)``.
    mu_fit : float
        Peak over the grid of ``sigma_max(D_fit M D_fit^-1)`` with the fits made after this
        iteration (what the next K step minimizes).
    fit_orders : tuple of int
        Order of each fitted D scaling (performance block excluded).
    controller_order : int
        States of the balanced, minimal K.
    seconds : float
        Wall time of the iteration [s].
    fit_error : float
        Largest ``|log |D_fit| - log d_raw|`` (natural log) over the frequencies where mu is
        within 5 % of its peak: the fits checked against the raw AB13MD scalings (nan on the
        sb10yd path, which checks the scaled norm only).
    step : float
        Extrapolation ``beta`` of the D scalings chosen by the line search for the next K
        step, ``D = D_fit (D_fit / D_used)^beta`` in parameter space (0: the plain fit; nan
        on the sb10yd path and after the last iteration).
    evals : int
        Evaluations of the direct D search (:mod:`controllers.robust.synthesis.d_search`)
        that made this row's scalings (0: a D-K iteration).

    """

    iteration: int
    gamma: float
    mu_upper: float
    mu_lower: float
    mu_fit: float
    fit_orders: tuple[int, ...]
    controller_order: int
    seconds: float
    fit_error: float = math.nan
    step: float = math.nan
    evals: int = 0


@dataclass(frozen=True)
class MusynResult:
    """Outcome of :func:`musyn`.

    Attributes
    ----------
    K : control.StateSpace
        Controller of the best iteration (reduced when ``reduce_order`` was given),
        ``u = K y``; continuous when P is.
    mu_peak : float
        Peak of the mu upper bound of ``F_l(P, K)`` on the final (refined) grid.
    gamma : float
        Certified bound: ``ab13dd`` norm of the D-scaled closed loop, ``>= mu`` at every
        frequency, not only on the grid.
    history : list of MusynIteration
        Every iteration run, in order.
    best_iteration : int
        1-based index of the returned controller's iteration.
    omega : ndarray
        Final grid [rad/s].
    bounds : MuBounds
        ``mussv`` of the returned closed loop on ``omega``.

    """

    K: control.StateSpace
    mu_peak: float
    gamma: float
    history: list[MusynIteration]
    best_iteration: int
    omega: FloatArray
    bounds: MuBounds


@dataclass(frozen=True)
class DKProblem:
    """What every D-K iteration needs: the plant, its partition, the structure, the options."""

    P: control.StateSpace
    nmeas: int
    ncon: int
    structure: BlockStructure
    layout: ChannelLayout
    discrete: bool
    dt: float | None  # sample time [s]; None in continuous time
    fit_order: int | Literal["auto"]
    max_fit_order: int
    fit_tol: float
    hopts: dict[str, Any]  # keyword arguments of hinfsyn_verified
    verbose: bool
    search: int = 0  # evaluations of the direct D search after the loop (log path; 0: none)


@dataclass(frozen=True)
class DKBest:
    """The iteration with the lowest mu peak so far."""

    mu: float
    K: control.StateSpace
    it: int
    fits_used: list[control.StateSpace] | None  # the D fits its K step scaled P with
    fits_after: list[control.StateSpace]  # the D fits made from its mu step
    gamma: float
    fits_wide: list[control.StateSpace] | None = None  # fits refined on a widened grid


def report(rec: MusynIteration, verbose: bool) -> None:
    """Log one row of the progress table (and print it when ``verbose``)."""
    line = (f"{rec.iteration:5d} {rec.gamma:8.4f} {rec.mu_upper:9.4f} {rec.mu_lower:9.4f} "
            f"{rec.mu_fit:8.4f}  {','.join(map(str, rec.fit_orders)):>8s} {rec.fit_error:8.4f} "
            f"{rec.controller_order:8d} {rec.step:5.1f} {rec.seconds:9.2f}")
    _LOG.info(line)
    if verbose:
        print(line)


def converged(history: list[MusynIteration], tol: float) -> bool:
    """Whether the best mu peak improved by less than ``tol`` over the last two iterations."""
    peaks = [min(h.mu_upper for h in history[: j + 1]) for j in range(len(history))]
    return len(peaks) >= 3 and peaks[-3] - peaks[-1] < tol * peaks[-3]
