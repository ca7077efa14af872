"""The belief-aware ideal tracker: the reference projected onto the believed safe set.

A controller that knows only the believed obstacle centre c_b can at best follow the point of
the safe set {p : h_b(p) >= m} nearest to the reference, with
h_b(p) = ||p - c_b|| - (R_o + d_s) the barrier at the believed centre and m >= 0 a margin [m].
That set is the complement of the open disc of radius rho = R_o + d_s + m around c_b, and its
Euclidean projection is radial: a point with ||p - c_b|| >= rho stays, a point inside moves
along (p - c_b) to the distance rho. At the centre itself every point of the circle is nearest;
the tie rule here takes the direction +x, (1, 0).

The ideal tracker follows the projected reference exactly; its tracking error is
||p_proj - p_ref|| and its safety is judged at the true centre (``docs/formulation.md``,
"The belief-aware limit").
"""

from __future__ import annotations

import numpy as np

from testbed.arm.reference import JointTrajectory, inverse_kinematics
from testbed.arm.types import Array
from testbed.errors import ScenarioError

#: Direction a point exactly at the believed centre is moved along (the tie rule).
TIE_DIRECTION: tuple[float, float] = (1.0, 0.0)


def project_outside_disc(p_ref: Array, centre: Array, ring_radius: float,
                         margin: float = 0.0) -> Array:
    """Euclidean projection of points onto {p : ||p - centre|| - ring_radius >= margin}.

    Parameters
    ----------
    p_ref : array, shape (..., 2)
        Reference positions [m].
    centre : array, shape (2,) or broadcastable to p_ref
        Believed obstacle centre c_b [m] (one per leading index allowed, e.g. (S, 1, 2)).
    ring_radius : float
        Radius of the safety ring, R_o + d_s [m].
    margin : float
        Extra clearance m >= 0 beyond the ring [m].

    Returns
    -------
    array, shape of the broadcast of p_ref and centre
        Projected positions [m]: unchanged outside the disc of radius ring_radius + margin,
        on its circle otherwise; a point exactly at the centre goes along ``TIE_DIRECTION``.

    Raises
    ------
    ScenarioError
        If ring_radius + margin is not positive or margin < 0.

    """
    if margin < 0 or ring_radius + margin <= 0:
        raise ScenarioError(f"projection needs margin >= 0 and ring_radius + margin > 0, got "
                            f"ring_radius={ring_radius}, margin={margin}")
    p = np.asarray(p_ref, dtype=float)
    c = np.asarray(centre, dtype=float)
    rho = ring_radius + margin
    d = p - c
    dist = np.hypot(d[..., 0], d[..., 1])
    inside = dist < rho
    at_centre = dist == 0.0
    safe_dist = np.where(at_centre, 1.0, dist)
    direction = np.where(at_centre[..., None], np.asarray(TIE_DIRECTION), d / safe_dist[..., None])
    moved = c + rho * direction
    return np.where(inside[..., None], moved, np.broadcast_to(p, moved.shape))


def disc_barrier(p: Array, centre: Array, ring_radius: float) -> Array:
    """h(p) = ||p - centre|| - ring_radius for positions p (..., 2) [m]; shape (...)."""
    d = np.asarray(p, dtype=float) - np.asarray(centre, dtype=float)
    return np.asarray(np.hypot(d[..., 0], d[..., 1]) - ring_radius, dtype=np.float64)


def project_reference(traj: JointTrajectory, centre: Array, ring_radius: float,
                      margin: float, dt: float) -> JointTrajectory:
    """The joint reference of the end-effector reference projected onto {h >= margin}.

    Unmoved rows keep the reference exactly; the moved arc (and one row either side) gets the
    inverse kinematics of the projected positions, with the reference's tool angle and elbow,
    and velocities and accelerations by central differences on the control grid.

    Parameters
    ----------
    traj : JointTrajectory
        The reference on the control grid.
    centre : array (2,)
        Believed obstacle centre [m].
    ring_radius : float
        R_o + d_s [m].
    margin : float
        Extra clearance m >= 0 [m].
    dt : float
        Control period [s].

    """
    p = project_outside_disc(traj.p, centre, ring_radius, margin)
    moved = np.any(p != traj.p, axis=1)
    if not moved.any():
        return traj
    near = moved | np.roll(moved, 1) | np.roll(moved, -1)
    near[0], near[-1] = moved[0], moved[-1]
    q0 = traj.q[0]
    tool, elbow = float(np.sum(q0)), 1 if q0[1] >= 0 else -1
    q = traj.q.copy()
    q[moved] = inverse_kinematics(p[moved], tool, elbow)
    qdot, qddot = traj.qdot.copy(), traj.qddot.copy()
    fd_qdot = np.gradient(q, dt, axis=0)
    qdot[near] = fd_qdot[near]
    qddot[near] = np.gradient(qdot, dt, axis=0)[near]
    return JointTrajectory(t=traj.t, p=p, q=q, qdot=qdot, qddot=qddot)
