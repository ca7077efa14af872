"""Textbook problems used by the tests and the benchmarks."""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from controllers.robust.structure.lft import UReal

#: BLK of :func:`real_parameter_plant`: the two real parameters, then the 1x2 performance block.
REAL_PARAMETER_BLK = [[-1, 0], [-1, 0], [1, 2]]

#: BLK of the distillation robust-performance problem: two input-uncertainty scalars, then the
#: 2x2 performance block.
DISTILLATION_BLK = [[1, 0], [1, 0], [2, 2]]


def distillation_plant(a_low: float = 1e-4) -> control.StateSpace:
    """Skogestad & Postlethwaite Sec. 8.12.4: the distillation column's generalized plant.

    G(s) = [[87.8, -86.4], [108.2, -109.6]] / (75 s + 1), diagonal input uncertainty
    w_I = (s + 0.2)/(0.5 s + 1), performance w_P = (s/2 + 0.05)/(s + 0.05 a_low).

    Parameters
    ----------
    a_low : float
        A of w_P: the integrator is moved to s = -0.05 A so H-inf synthesis is well posed.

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
    return control.minreal(p, verbose=False)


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
