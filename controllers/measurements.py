"""Measurement groups: the named signals an LTI controller can take as inputs.

A group is *state-linear*, y = state_gain @ [q; qdot] + reference(traj)[k], which the LTI
executor folds into one precomputed matrix, or *nonlinear*, filled every step by
``write(obs, context, out, params)`` with the group's parameters from the controller sidecar.
All signals are computed from the *measured* state and the *believed* obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.base import ControllerContext, Observation
from testbed.arm.kinematics import LINK_LENGTHS, end_effector_offset
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.errors import ControllerError

Writer = Callable[[Observation, ControllerContext, Array, Mapping[str, float]], None]
RowSource = Callable[[JointTrajectory], Array]
#: The group of the DSA-mu safety signal: a design with it reports ``safety_active``, the
#: steps where the signal is non-zero (h < ``activation_m``), as its diagnostics.
SAFETY_SIGNAL = "safety_signal"


@dataclass(frozen=True)
class Measurement:
    """A named group of measured signals.

    Attributes
    ----------
    size : int
        Number of signals.
    units : str
        Units of the signals.
    state_gain : array (size, 6), optional
        Gain on the measured state [q; qdot] of a state-linear group.
    reference : callable, optional
        ``reference(traj) -> (N, size)``, the reference part of a state-linear group.
    write : callable, optional
        Writer of a nonlinear group.
    params : tuple of str
        Names of the parameters a nonlinear group needs from the sidecar's ``input_params``.

    """

    size: int
    units: str
    state_gain: Array | None = None
    reference: RowSource | None = None
    write: Writer | None = None
    params: tuple[str, ...] = ()

    @property
    def linear(self) -> bool:
        """True for a state-linear group."""
        return self.write is None


def _barrier_h(
    obs: Observation, ctx: ControllerContext, out: Array, params: Mapping[str, float]
) -> None:
    out[0] = ctx.barrier.h(obs.q)


def _along_normal(dx: Any, dy: Any, dist: Any, trig: tuple[Any, ...],
                  phi: Any) -> tuple[Any, Any, Any]:
    """J^+ n phi for the link angles' cos/sin ``trig`` (floats or arrays)."""
    l1, l2, l3 = LINK_LENGTHS
    c1, c2, c3, s1, s2, s3 = trig
    nx, ny = dx / dist, dy / dist
    # J columns: joint j moves links j..3.
    jx3, jy3 = -l3 * s3, l3 * c3
    jx2, jy2 = jx3 - l2 * s2, jy3 + l2 * c2
    jx1, jy1 = jx2 - l1 * s1, jy2 + l1 * c1
    a = jx1 * jx1 + jx2 * jx2 + jx3 * jx3
    b = jx1 * jy1 + jx2 * jy2 + jx3 * jy3
    d = jy1 * jy1 + jy2 * jy2 + jy3 * jy3
    det = a * d - b * b
    vx = (d * nx - b * ny) / det * phi
    vy = (a * ny - b * nx) / det * phi
    return jx1 * vx + jy1 * vy, jx2 * vx + jy2 * vy, jx3 * vx + jy3 * vy


def safety_signal(q: Array, centre: tuple[float, float], ring_radius: float,
                  activation_m: float) -> tuple[float, float, float, float]:
    """The DSA-mu safety measurement s = max(0, h_act - h(q)) J^+(q) n(q), and h.

    ``n`` is the unit vector from the obstacle centre to the end-effector, J the position
    Jacobian and J^+ = J^T (J J^T)^-1, so s is the joint motion that moves the end-effector
    outward by the barrier deficiency phi = max(0, h_act - h) [rad]. Scalar float code: a few
    microseconds per call.

    Returns
    -------
    s1, s2, s3 : float
        The safety signal [rad].
    h : float
        Barrier value at q [m].

    """
    dx, dy, dist, trig = end_effector_offset(float(q[0]), float(q[1]), float(q[2]), centre[0],
                                             centre[1], math.cos, math.sin, math.hypot)
    h = dist - ring_radius
    phi = activation_m - h
    if phi <= 0.0:
        return 0.0, 0.0, 0.0, h
    s1, s2, s3 = _along_normal(dx, dy, dist, trig, phi)
    return s1, s2, s3, h


def safety_signals(q: Array, centres: Array, ring_radius: float, activation_m: float) -> Array:
    """:func:`safety_signal` for N runs at once: q (N, 3) [rad], centres (N, 2) [m] -> (N, 3)."""
    dx, dy, dist, trig = end_effector_offset(q[:, 0], q[:, 1], q[:, 2], centres[:, 0],
                                             centres[:, 1], np.cos, np.sin, np.hypot)
    phi = activation_m - (dist - ring_radius)
    s = np.stack(_along_normal(dx, dy, dist, trig, phi), axis=1)
    s[phi <= 0.0] = 0.0
    return s


def safety_signal_kind(activation_m: float) -> str:
    """What ``safety_active`` marks for a signal that switches on at ``activation_m`` [m]."""
    return f"safety signal on (h < {1e3 * activation_m:g} mm)"


def _safety_signal(
    obs: Observation, ctx: ControllerContext, out: Array, params: Mapping[str, float]
) -> None:
    bar = ctx.barrier
    s1, s2, s3, _ = safety_signal(obs.q, bar.centre, bar.ring_radius, params["activation_m"])
    out[0] = s1
    out[1] = s2
    out[2] = s3


_I3, _Z3 = np.eye(3), np.zeros((3, 3))

#: Measurement groups by name. Later designs register theirs with :func:`register_measurement`.
MEASUREMENTS: dict[str, Measurement] = {
    "tracking_error": Measurement(3, "rad", np.hstack([-_I3, _Z3]), lambda tr: tr.q),
    "reference_velocity": Measurement(3, "rad/s", np.hstack([_Z3, _Z3]), lambda tr: tr.qdot),
    "joint_velocity": Measurement(3, "rad/s", np.hstack([_Z3, _I3]), None),
    "velocity_error": Measurement(3, "rad/s", np.hstack([_Z3, -_I3]), lambda tr: tr.qdot),
    "barrier_h": Measurement(1, "m", write=_barrier_h),
    SAFETY_SIGNAL: Measurement(3, "rad", write=_safety_signal, params=("activation_m",)),
}


def register_measurement(name: str, measurement: Measurement) -> None:
    """Add a measurement group (refuses to replace an existing one)."""
    if name in MEASUREMENTS:
        raise ControllerError(f"measurement group {name!r} already exists")
    if measurement.linear and (
        measurement.state_gain is None or measurement.state_gain.shape != (measurement.size, 6)
    ):
        raise ControllerError(
            f"{name}: a state-linear group needs state_gain of shape ({measurement.size}, 6)"
        )
    MEASUREMENTS[name] = measurement
