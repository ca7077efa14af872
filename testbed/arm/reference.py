"""Circular end-effector reference and its analytic inverse kinematics.

The 3-DOF redundancy is resolved by a fixed tool angle phi = q1 + q2 + q3 (the end-effector
keeps its orientation), which leaves a 2-link problem for the wrist with a chosen elbow branch.
q_d, qdot_d and qddot_d are precomputed on the control grid, from the analytic path derivatives
through the task Jacobian: qdot_d = J^-1 [pdot; 0], qddot_d = J^-1 ([pddot; 0] - Jdot qdot_d).

The path speed ramps up from rest with a quintic smoothstep over ``ramp_s``, so the arm starts at
rest on the reference with continuous acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.arm.kinematics import LINK_LENGTHS, task_jacobian, task_jacobian_dot_qdot
from testbed.arm.types import Array
from testbed.errors import ScenarioError


@dataclass(frozen=True)
class CirclePath:
    """A circle traced counter-clockwise by the end-effector.

    Parameters
    ----------
    centre : tuple of float
        Circle centre in the arm plane [m].
    radius : float
        Circle radius [m].
    period_s : float
        Time per lap once at full speed [s].
    ramp_s : float
        Duration of the smooth speed ramp from rest [s].
    phase_at_crossing : float
        Path angle, seen from the centre, at time ``crossing_time_s`` [rad].
    crossing_time_s : float
        Time at which the path passes ``phase_at_crossing`` [s].
    tool_angle : float
        Fixed end-effector orientation phi = q1 + q2 + q3 [rad].
    elbow : int
        Elbow branch: +1 gives q2 > 0, -1 gives q2 < 0.

    """

    centre: tuple[float, float] = (0.85, 0.0)
    radius: float = 0.15
    period_s: float = 6.0
    ramp_s: float = 1.0
    phase_at_crossing: float = np.pi / 4
    crossing_time_s: float = 2.0
    tool_angle: float = 0.0
    elbow: int = 1

    def __post_init__(self) -> None:
        if not (self.radius > 0 and self.period_s > 0 and self.ramp_s >= 0):
            raise ScenarioError(
                f"circle needs radius > 0, period_s > 0, ramp_s >= 0; got radius={self.radius}, "
                f"period_s={self.period_s}, ramp_s={self.ramp_s}"
            )
        if self.elbow not in (-1, 1):
            raise ScenarioError(f"elbow must be +1 or -1, got {self.elbow!r}")

    def _ramped_time(self, t: Array) -> tuple[Array, Array, Array]:
        """Ramped time s(t) and its first two derivatives."""
        t = np.asarray(t, dtype=float)
        if self.ramp_s == 0:
            return t.copy(), np.ones_like(t), np.zeros_like(t)
        x = np.clip(t / self.ramp_s, 0.0, 1.0)
        s = np.where(t < self.ramp_s, self.ramp_s * (2.5 * x**4 - 3 * x**5 + x**6),
                     t - 0.5 * self.ramp_s)
        sdot = 10 * x**3 - 15 * x**4 + 6 * x**5
        sddot = np.where(t < self.ramp_s, (30 * x**2 - 60 * x**3 + 30 * x**4) / self.ramp_s, 0.0)
        return s, sdot, sddot

    def position(self, t: Array) -> tuple[Array, Array, Array]:
        """Path position, velocity and acceleration at times t.

        Returns
        -------
        p, pdot, pddot : arrays, shape (N, 2)
            [m], [m/s], [m/s^2].

        """
        omega = 2 * np.pi / self.period_s
        s, sdot, sddot = self._ramped_time(np.atleast_1d(t))
        s_cross, _, _ = self._ramped_time(np.array([self.crossing_time_s]))
        theta = self.phase_at_crossing + omega * (s - s_cross[0])
        radial = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        tangent = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
        rate = (omega * sdot)[:, None]
        p = np.asarray(self.centre) + self.radius * radial
        pdot = self.radius * rate * tangent
        pddot = self.radius * (omega * sddot[:, None] * tangent - rate**2 * radial)
        return p, pdot, pddot


def inverse_kinematics(p: Array, tool_angle: float, elbow: int) -> Array:
    """Joint angles putting the end-effector at p with orientation tool_angle.

    Parameters
    ----------
    p : array, shape (N, 2)
        End-effector positions [m].
    tool_angle : float
        phi = q1 + q2 + q3 [rad].
    elbow : int
        +1 or -1, the sign of q2.

    Returns
    -------
    array, shape (N, 3)
        Joint angles [rad].

    Raises
    ------
    ScenarioError
        If a point is out of reach of the wrist.

    """
    l1, l2, l3 = LINK_LENGTHS
    w = np.asarray(p, dtype=float) - l3 * np.array([np.cos(tool_angle), np.sin(tool_angle)])
    c2 = (np.sum(w**2, axis=-1) - l1**2 - l2**2) / (2 * l1 * l2)
    if np.any(np.abs(c2) > 1.0):
        raise ScenarioError(
            "reference leaves the reachable workspace: "
            f"cos(q2) reaches {np.max(np.abs(c2)):.3f} > 1"
        )
    q2 = elbow * np.arccos(c2)
    q1 = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    q3 = tool_angle - q1 - q2
    return np.stack([q1, q2, q3], axis=-1)


@dataclass(frozen=True)
class JointTrajectory:
    """The reference sampled on the control grid (read-only arrays).

    Attributes
    ----------
    t : array, shape (N,)
        Control instants k * dt [s].
    p : array, shape (N, 2)
        End-effector reference p_ref [m].
    q, qdot, qddot : arrays, shape (N, 3)
        q_d [rad], qdot_d [rad/s], qddot_d [rad/s^2].

    """

    t: Array
    p: Array
    q: Array
    qdot: Array
    qddot: Array

    def __post_init__(self) -> None:
        for name in ("t", "p", "q", "qdot", "qddot"):
            getattr(self, name).setflags(write=False)


def sample_trajectory(path: CirclePath, dt: float, duration_s: float) -> JointTrajectory:
    """Precompute q_d, qdot_d, qddot_d at t = 0, dt, ..., < duration_s (plus the end point).

    Parameters
    ----------
    path : CirclePath
        The end-effector path.
    dt : float
        Control period [s].
    duration_s : float
        Length of the run [s].

    """
    n = int(round(duration_s / dt)) + 1
    t = np.arange(n, dtype=np.float64) * dt
    p, pdot, pddot = path.position(t)
    q = inverse_kinematics(p, path.tool_angle, path.elbow)
    jac = task_jacobian(q)
    zeros = np.zeros((n, 1))
    qdot = np.linalg.solve(jac, np.concatenate([pdot, zeros], axis=1)[..., None])[..., 0]
    bias = task_jacobian_dot_qdot(q, qdot)
    rhs = np.concatenate([pddot, zeros], axis=1) - bias
    qddot = np.asarray(np.linalg.solve(jac, rhs[..., None])[..., 0], dtype=np.float64)
    return JointTrajectory(t=t, p=p, q=q, qdot=qdot, qddot=qddot)
