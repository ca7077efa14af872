"""Scene overlays of the videos: the reference circle and the end-effector trail, as lines.

The overlays are ``mjGEOM_LINE`` geoms appended to a ``mujoco.MjvScene`` after
``update_scene`` (one per segment, ~0.01 ms each on llvmpipe, a capsule costs ~0.2 ms), drawn
at :data:`OVERLAY_Z`, just above the links. :func:`world_to_pixel` projects world points into a
frame, so tests can check where the overlay landed.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.arm.kinematics import forward_kinematics
from testbed.arm.model import ARM_PLANE_Z

#: Height of the overlay lines [m]: just above the links (radius <= 0.025 m).
OVERLAY_Z = ARM_PLANE_Z + 0.03
LINE_WIDTH_PX = 2.0
REFERENCE_RGBA = np.array([0.1, 0.55, 0.1, 1.0], dtype=np.float32)
TRAIL_RGBA = np.array([0.1, 0.25, 0.9, 1.0], dtype=np.float32)
_ZERO3 = np.zeros(3)
_EYE9 = np.eye(3).ravel()


def world_to_pixel(model: mujoco.MjModel, data: mujoco.MjData, camera: str,
                   points: ArrayLike, size: tuple[int, int]) -> NDArray:
    """Project world points [m], shape (N, 3), to (column, row) pixels of a frame of ``size``.

    Handles perspective (``fovy`` in degrees) and orthographic (``fovy`` = height in metres)
    cameras; ``data`` must hold the camera pose (``mj_camlight``).
    """
    cam = model.camera(camera)
    pos, rot = data.cam_xpos[cam.id], data.cam_xmat[cam.id].reshape(3, 3)
    p_cam = (np.atleast_2d(np.asarray(points, dtype=float)) - pos) @ rot  # camera frame
    width, height = size
    if model.cam_projection[cam.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC:
        scale = np.full(len(p_cam), height / float(cam.fovy[0]))
    else:  # the camera looks along its -z axis
        scale = 0.5 * height / math.tan(math.radians(float(cam.fovy[0])) / 2) / -p_cam[:, 2]
    return np.stack([0.5 * width + scale * p_cam[:, 0], 0.5 * height - scale * p_cam[:, 1]],
                    axis=-1)


def add_polyline(scene: mujoco.MjvScene, points: NDArray, rgba: NDArray,
                 fade: bool = False) -> int:
    """Append line segments to ``scene`` (capped at ``scene.maxgeom``); return how many dropped."""
    n = len(points) - 1
    room = max(0, min(n, scene.maxgeom - scene.ngeom))
    colour = rgba.copy()
    for i in range(n - room, n):  # when capped, keep the newest segments
        if fade:  # older trail segments blend towards white
            w = 0.25 + 0.75 * (i + 1) / n
            colour[:3] = 1.0 - w * (1.0 - rgba[:3])
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE9, colour)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, LINE_WIDTH_PX,
                             points[i], points[i + 1])
        scene.ngeom += 1
    return n - room


def reference_ring(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray:
    """Closed polyline [m], shape (M + 1, 3), through the scene's M ``ref_XX`` marker sites.

    Drawn at :data:`OVERLAY_Z`; ``data`` must hold the site positions (``mj_kinematics``).
    """
    ids = [i for i in range(model.nsite) if model.site(i).name.startswith("ref_")]
    ring = np.array(data.site_xpos[ids])
    ring[:, 2] = OVERLAY_Z
    return np.vstack([ring, ring[:1]])


def trail_points(q: ArrayLike) -> NDArray:
    """End-effector positions [m], shape (N, 3), at :data:`OVERLAY_Z` for joint angles (N, 3)."""
    p_e = forward_kinematics(np.asarray(q))
    return np.column_stack([p_e, np.full(len(p_e), OVERLAY_Z)])
