"""Textbook problems used by the tests and the benchmarks."""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from controllers.robust._types import FloatArray
from controllers.robust.structure.lft import UReal

#: BLK of :func:`real_parameter_plant`: the two real parameters, then the 1x2 performance block.
REAL_PARAMETER_BLK = [[-1, 0], [-1, 0], [1, 2]]

#: BLK of the distillation robust-performance problem: two input-uncertainty scalars, then the
#: 2x2 performance block.
DISTILLATION_BLK = [[1, 0], [1, 0], [2, 2]]


def distillation_plant(a_low: float = 1e-4, minimal: bool = True) -> control.StateSpace:
    """Skogestad & Postlethwaite Sec. 8.12.4: the distillation column's generalized plant.

    G(s) = [[87.8, -86.4], [108.2, -109.6]] / (75 s + 1), diagonal input uncertainty
    w_I = (s + 0.2)/(0.5 s + 1), performance w_P = (s/2 + 0.05)/(s + 0.05 a_low).

    Parameters
    ----------
    a_low : float
        A of w_P: the integrator is moved to s = -0.05 A so H-inf synthesis is well posed.
    minimal : bool
        True: the minimal realization (6 states); False: the blocks stacked as they are built
        (8 states: the plant's two lags appear twice), the same transfer function.

    Returns
    -------
    control.StateSpace
        Inputs [w_Delta (2), w (2), u (2)], outputs [z_Delta (2), z_P (2), v (2)],
        v = -(G (u + w_Delta) + w).

    """
    g0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    lag = control.ss(control.tf([1.0], [75.0, 1.0]))
    g = control.append(lag, lag) * control.ss([], [], [], g0)
    wi = control.ss(control.tf([1.0, 0.2], [0.5, 1.0]))
    wp = control.ss(control.tf([0.5, 0.05], [1.0, 0.05 * a_low]))
    i2, z2 = np.eye(2), np.zeros((2, 2))
    y = g * control.ss([], [], [], np.hstack([i2, z2, i2])) + control.ss(
        [], [], [], np.hstack([z2, i2, z2]))
    parts = (control.append(wi, wi) * control.ss([], [], [], np.hstack([z2, z2, i2])),
             control.append(wp, wp) * y, -1.0 * y)
    p = control.ss(sla.block_diag(*[s.A for s in parts]), np.vstack([s.B for s in parts]),
                   sla.block_diag(*[s.C for s in parts]), np.vstack([s.D for s in parts]))
    return control.minreal(p, verbose=False) if minimal else p


def change_coordinates(p: control.StateSpace, cond: float = 1e3,
                       seed: int = 0) -> control.StateSpace:
    """``p`` in the state coordinates ``x = T x_new``, ``T`` dense with condition number ``cond``.

    ``T = Q1 diag(logspace(0, log10 cond, n)) Q2`` with random orthogonal ``Q1``, ``Q2``
    (``seed``); the transfer function is unchanged.
    """
    rng = np.random.default_rng(seed)
    n = p.nstates
    q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    t = q1 @ np.diag(np.logspace(0.0, np.log10(cond), n)) @ q2
    ti = np.linalg.inv(t)
    return control.ss(ti @ p.A @ t, ti @ p.B, p.C @ t, p.D)


def distillation_formulations() -> dict[str, tuple[control.StateSpace, FloatArray]]:
    """The distillation problem posed six ways: realizations and grids [rad/s] of musyn.

    Three grids (60, 150 and 300 points over 1e-3..1e3 rad/s), the minimal and a non-minimal
    realization, and dense state-coordinate changes (condition number 1e3) of both. Every
    member has the transfer function of :func:`distillation_plant`.
    """
    grid = {n: np.logspace(-3.0, 3.0, n) for n in (60, 150, 300)}
    return {
        "minimal/60": (distillation_plant(), grid[60]),
        "coordinates/60": (change_coordinates(distillation_plant()), grid[60]),
        "minimal/150": (distillation_plant(), grid[150]),
        "non-minimal/150": (distillation_plant(minimal=False), grid[150]),
        "minimal/300": (distillation_plant(), grid[300]),
        "non-minimal+coordinates/300": (
            change_coordinates(distillation_plant(minimal=False), seed=1), grid[300]),
    }


def real_parameter_plant(k: UReal | None = None, a: UReal | None = None) -> control.StateSpace:
    """A first-order plant with a real uncertain gain and pole, for mixed-mu synthesis.

    ``G(s) = k / (s + a)``, ``k = 1 +- 50 %``, ``a = 1 +- 50 %`` (:class:`UReal`), pulled out
    as two real scalars: ``x' = -a x + k u``. Sensitivity performance
    ``w_P = (s/2 + 0.5)/(s + 0.005)`` on ``e = r - y`` and a control weight 0.1.

    Returns
    -------
    control.StateSpace
        Inputs ``[w_a, w_k, r, u]``, outputs ``[z_a, z_k, w_P e, 0.1 u, e]``: ``z_a = x`` feeds
        ``delta_a`` (``w_a = delta_a z_a`` enters ``x'`` as ``-scale_a w_a``), ``z_k = u`` feeds
        ``delta_k``. BLK :data:`REAL_PARAMETER_BLK`.

    """
    k = k or UReal("k", 1.0, percent=50)
    a = a or UReal("a", 1.0, percent=50)
    # states [x, x_p]: plant, performance weight (x_p' = -0.005 x_p + e, w_P e = c x_p + e / 2)
    aw, cw, dw = -0.005, 0.5 - 0.005 / 2, 0.5
    am = np.array([[-a.center, 0.0], [-1.0, aw]])
    bm = np.array([[-a.scale, k.scale, 0.0, k.center], [0.0, 0.0, 1.0, 0.0]])
    cm = np.array([[1.0, 0.0], [0.0, 0.0], [-dw, cw], [0.0, 0.0], [-1.0, 0.0]])
    dm = np.array([[0, 0, 0, 0], [0, 0, 0, 1.0], [0, 0, dw, 0], [0, 0, 0, 0.1], [0, 0, 1.0, 0]])
    return control.ss(am, bm, cm, dm)
