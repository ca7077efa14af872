"""Result records of :func:`controllers.robust.dk.musyn` (re-exported there)."""

from __future__ import annotations

from dataclasses import dataclass

import control

from controllers.robust._types import FloatArray
from controllers.robust.mu import MuBounds

__all__ = ["MusynIteration", "MusynResult"]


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

    """

    iteration: int
    gamma: float
    mu_upper: float
    mu_lower: float
    mu_fit: float
    fit_orders: tuple[int, ...]
    controller_order: int
    seconds: float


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
