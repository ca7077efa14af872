"""Planar kinematics of the 3-link arm and the obstacle barrier h(q).

All functions broadcast over leading dimensions: ``q`` may be ``(3,)`` or ``(N, 3)``.
Positions are in the horizontal plane of the arm, relative to the base axis [m];
angles are joint angles [rad] (MuJoCo's ``joint1..3``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from testbed.arm.types import Array

#: Link lengths l_1, l_2, l_3 of Table I [m].
LINK_LENGTHS: tuple[float, float, float] = (0.5, 0.4, 0.3)
#: Obstacle radius R_o of Table I [m].
OBSTACLE_RADIUS: float = 0.15
#: Minimum safety distance d_s of Table I [m].
SAFETY_DISTANCE: float = 0.05


def end_effector_offset(q1: Any, q2: Any, q3: Any, cx: Any, cy: Any,
                        cos: Callable[[Any], Any], sin: Callable[[Any], Any],
                        hypot: Callable[[Any, Any], Any]) -> tuple[Any, ...]:
    """End-effector offset (dx, dy) from a point (cx, cy) [m], its norm, and the links' cos/sin.

    The one fast geometry of the barrier: generic over floats (pass ``math.cos, math.sin,
    math.hypot``) and arrays (``np.cos, np.sin, np.hypot``), so single and batched controllers
    share one formula. Returns ``dx, dy, dist, (c1, c2, c3, s1, s2, s3)`` with c_j, s_j the
    cos/sin of the absolute angle of link j [rad].
    """
    l1, l2, l3 = LINK_LENGTHS
    a1 = q1
    a2 = a1 + q2
    a3 = a2 + q3
    c1, c2, c3 = cos(a1), cos(a2), cos(a3)
    s1, s2, s3 = sin(a1), sin(a2), sin(a3)
    dx = l1 * c1 + l2 * c2 + l3 * c3 - cx
    dy = l1 * s1 + l2 * s2 + l3 * s3 - cy
    return dx, dy, hypot(dx, dy), (c1, c2, c3, s1, s2, s3)


def _barrier_gradient(dx: Any, dy: Any, dist: Any, trig: tuple[Any, ...]) -> tuple[Any, ...]:
    """dh/dq_j = n . dp_e/dq_j for j = 1..3 (floats or arrays) [m/rad]."""
    l1, l2, l3 = LINK_LENGTHS
    c1, c2, c3, s1, s2, s3 = trig
    nx, ny = dx / dist, dy / dist
    sx3, cx3 = l3 * s3, l3 * c3  # joint j moves links j..3
    sx2, cx2 = sx3 + l2 * s2, cx3 + l2 * c2
    sx1, cx1 = sx2 + l1 * s1, cx2 + l1 * c1
    return ny * cx1 - nx * sx1, ny * cx2 - nx * sx2, ny * cx3 - nx * sx3


def _cumulative_angles(q: Array) -> Array:
    return np.cumsum(np.asarray(q, dtype=float), axis=-1)


def forward_kinematics(q: Array, lengths: tuple[float, ...] = LINK_LENGTHS) -> Array:
    """End-effector position p_e(q).

    Parameters
    ----------
    q : array, shape (..., 3)
        Joint angles [rad].
    lengths : tuple of float
        Link lengths [m].

    Returns
    -------
    array, shape (..., 2)
        End-effector position in the arm plane [m].

    """
    phi = _cumulative_angles(q)
    ell = np.asarray(lengths)
    return np.stack(
        [np.sum(ell * np.cos(phi), axis=-1), np.sum(ell * np.sin(phi), axis=-1)], axis=-1
    )


def position_jacobian(q: Array, lengths: tuple[float, ...] = LINK_LENGTHS) -> Array:
    """Jacobian d p_e / d q.

    Returns
    -------
    array, shape (..., 2, 3)
        Column j is the end-effector velocity per unit velocity of joint j [m/rad].

    """
    phi = _cumulative_angles(q)
    ell = np.asarray(lengths)
    # Column j sums the links j..2 (the links moved by joint j).
    sx = np.flip(np.cumsum(np.flip(ell * np.sin(phi), -1), -1), -1)
    cx = np.flip(np.cumsum(np.flip(ell * np.cos(phi), -1), -1), -1)
    return np.stack([-sx, cx], axis=-2)


def task_jacobian(q: Array, lengths: tuple[float, ...] = LINK_LENGTHS) -> Array:
    """Jacobian of the task coordinates (x, y, phi), phi = q1 + q2 + q3 the tool angle.

    Returns
    -------
    array, shape (..., 3, 3)

    """
    jp = position_jacobian(q, lengths)
    ones = np.ones(jp.shape[:-2] + (1, 3))
    return np.concatenate([jp, ones], axis=-2)


def task_jacobian_dot_qdot(
    q: Array, qdot: Array, lengths: tuple[float, ...] = LINK_LENGTHS
) -> Array:
    """The velocity-product term Jdot(q, qdot) qdot of the task Jacobian.

    Returns
    -------
    array, shape (..., 3)
        [m/s^2, m/s^2, rad/s^2]; the angle row is zero.

    """
    phi = _cumulative_angles(q)
    phidot = _cumulative_angles(qdot)
    ell = np.asarray(lengths)
    ax = -np.sum(ell * np.cos(phi) * phidot**2, axis=-1)
    ay = -np.sum(ell * np.sin(phi) * phidot**2, axis=-1)
    return np.stack([ax, ay, np.zeros_like(ax)], axis=-1)


@dataclass(frozen=True)
class Barrier:
    """The obstacle barrier h(q) = ||p_e(q) - p_o|| - (R_o + d_s).

    This is the geometric reading of the paper's eq. (7) (reading note 1): the paper's
    h = ||p_e - p_o|| - d_s ignores the obstacle radius and would allow the end-effector inside it.

    Parameters
    ----------
    centre : tuple of float
        Obstacle centre p_o in the arm plane [m].
    radius : float
        Obstacle radius R_o [m].
    safety_distance : float
        Minimum safety distance d_s [m].

    """

    centre: tuple[float, float]
    radius: float = OBSTACLE_RADIUS
    safety_distance: float = SAFETY_DISTANCE

    @property
    def ring_radius(self) -> float:
        """Radius of the safety ring R_o + d_s [m]: h = 0 on it."""
        return self.radius + self.safety_distance

    def distance(self, q: Array) -> Array:
        """Distance ||p_e(q) - p_o|| from the end-effector to the obstacle centre [m]."""
        return np.linalg.norm(forward_kinematics(q) - np.asarray(self.centre), axis=-1)

    def h(self, q: Array) -> Array:
        """Barrier value h(q) [m]; h >= 0 is the safe set."""
        return self.distance(q) - self.ring_radius

    def clearance(self, q: Array) -> Array:
        """Distance from the end-effector to the obstacle surface, ||p_e - p_o|| - R_o [m]."""
        return self.distance(q) - self.radius

    def gradient(self, q: Array) -> Array:
        """Gradient dh/dq = J_p(q)^T n, n the unit vector from p_o to p_e [m/rad].

        Returns
        -------
        array, shape (..., 3)

        """
        diff = forward_kinematics(q) - np.asarray(self.centre)
        n = diff / np.linalg.norm(diff, axis=-1, keepdims=True)
        return np.einsum("...i,...ij->...j", n, position_jacobian(q))

    def value_and_gradient(self, q: Array) -> tuple[Any, Array]:
        """h(q) [m] and grad h(q) [m/rad], fused: the fast path of safety filters and MPC.

        Equal to :meth:`h` and :meth:`gradient` to rounding (tests check both and a finite
        difference). One configuration ``q`` (3,) gives a float and a (3,) gradient in scalar
        code (a few microseconds); a batch (N, 3) gives arrays (N,) and (N, 3).
        """
        q = np.asarray(q, dtype=float)
        cx, cy = self.centre
        if q.ndim == 1:
            dx, dy, dist, trig = end_effector_offset(float(q[0]), float(q[1]), float(q[2]), cx,
                                                     cy, math.cos, math.sin, math.hypot)
            return dist - self.ring_radius, np.array(_barrier_gradient(dx, dy, dist, trig))
        dx, dy, dist, trig = end_effector_offset(q[:, 0], q[:, 1], q[:, 2], cx, cy, np.cos,
                                                 np.sin, np.hypot)
        return dist - self.ring_radius, np.stack(_barrier_gradient(dx, dy, dist, trig), axis=1)
