"""The L1 norm of an impulse response: the peak-to-peak gain of a stable continuous LTI system.

For y = g * w with g(t) = C e^{At} B + D delta(t), every entry obeys
|y_i(t)| <= sum_j (|D_ij| + int_0^inf |g_ij(t)| dt) ||w_j||_inf, and the bound is attained by a
sign pattern of w: the L1 norm is the exact L_inf-to-L_inf gain, never below the H-inf norm of
a SISO system (k / (s + a): both k / a; an underdamped second order: coth(pi zeta / (2
sqrt(1 - zeta^2))) against 1 / (2 zeta sqrt(1 - zeta^2))).

The response is propagated exactly, x_{k+1} = e^{A dt} x_k from x_0 = B, in segments whose step
resolves the fastest mode still alive (dt = :data:`RESOLUTION` / |lambda|), and integrated by the
trapezoidal rule until every mode has decayed by e^-:data:`DECAY`.
"""

from __future__ import annotations

import control as ct
import numpy as np
import scipy.linalg

from testbed.arm.types import Array
from testbed.errors import TestbedError

#: Radians of the fastest live mode per step.
RESOLUTION = 0.02
#: A mode is dead once e^{Re(lambda) t} < e^-DECAY.
DECAY = 36.0
#: Steps per segment (the step is re-chosen between segments).
SEGMENT_STEPS = 2000
#: Most steps in all (a guard against a nearly unstable system).
MAX_STEPS = 2_000_000


def impulse_l1(sys: ct.StateSpace) -> Array:
    """int_0^inf |g_ij(t)| dt + |D_ij| for every entry (p, m) of a stable continuous system.

    Raises
    ------
    TestbedError
        If ``sys`` is discrete, unstable or marginally stable, or needs over :data:`MAX_STEPS`.

    """
    if not ct.isctime(sys, strict=True):
        raise TestbedError("the L1 norm here is of a continuous-time system (dt = 0)")
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    out = np.abs(d).copy()
    if a.shape[0] == 0:
        return out
    lam = np.linalg.eigvals(a)
    if np.max(lam.real) >= 0:
        raise TestbedError(f"the system is not stable (pole at {lam[np.argmax(lam.real)]:.3g})")
    t, x, steps = 0.0, b.copy(), 0
    g_prev = np.abs(c @ x)
    end = DECAY / float(np.min(-lam.real))
    while t < end:
        live = lam[lam.real * t > -DECAY]
        dt = RESOLUTION / float(np.max(np.abs(live)))
        phi = scipy.linalg.expm(a * dt)
        n = min(SEGMENT_STEPS, max(1, int(np.ceil((end - t) / dt))))
        for _ in range(n):
            x = phi @ x
            g = np.abs(c @ x)
            out += 0.5 * dt * (g_prev + g)
            g_prev = g
        t += n * dt
        steps += n
        if steps > MAX_STEPS:
            raise TestbedError(f"the impulse response needs over {MAX_STEPS} steps (slowest "
                               f"mode {np.min(-lam.real):.3g} rad/s)")
    return out


def peak_to_peak(sys: ct.StateSpace) -> float:
    """The induced L_inf gain (vectors in the max norm): the largest row sum of the L1 norms."""
    return float(np.max(np.sum(impulse_l1(sys), axis=1)))
