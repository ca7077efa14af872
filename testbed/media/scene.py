"""The GL side of the recorder: a render-only copy of the scene model and its ``mujoco.Renderer``.

:func:`render_copy` gives the recorder its own model and MjData, so rendering never touches the
simulated run; it also turns off what costs a CPU rasterizer most (multisampling, the floor's
checker texture) and can make the camera orthographic. :func:`open_renderer` opens the
offscreen context (EGL with ``MUJOCO_GL=egl``) with shadows and reflections off.
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from testbed.errors import RenderError

_PLAIN_RGB = np.float32(0.545)  # renders as the checker's mean grey, ~225 / 255
_ORTHO = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC


def render_copy(model: mujoco.MjModel, data: mujoco.MjData, camera_id: int, *,
                textures: bool, orthographic: bool) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A private copy of ``model`` to render from, and its MjData posed at ``data.qpos``.

    The copy has no multisampling, plain materials unless ``textures``, and, when
    ``orthographic``, camera ``camera_id`` made orthographic with the frame height its
    perspective view has at ``model.stat.center`` [m].
    """
    own_model = copy.deepcopy(model)
    own_model.vis.quality.offsamples = 0
    if not textures:
        textured = np.any(own_model.mat_texid >= 0, axis=-1)
        own_model.mat_rgba[textured, :3] *= _PLAIN_RGB
        own_model.mat_texid[:] = -1
    own = mujoco.MjData(own_model)
    own.qpos[:] = data.qpos
    mujoco.mj_kinematics(own_model, own)
    mujoco.mj_camlight(own_model, own)
    if orthographic and own_model.cam_projection[camera_id] != _ORTHO:
        view = -own.cam_xmat[camera_id].reshape(3, 3)[:, 2]
        depth = float(np.dot(own_model.stat.center - own.cam_xpos[camera_id], view))
        fovy = math.radians(float(own_model.cam_fovy[camera_id]))
        own_model.cam_projection[camera_id] = _ORTHO
        own_model.cam_fovy[camera_id] = 2 * depth * math.tan(fovy / 2)  # frame height [m]
    return own_model, own


def open_renderer(model: mujoco.MjModel, size: tuple[int, int]) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``size`` = (width, height) [px], shadows and reflections off."""
    try:
        renderer = mujoco.Renderer(model, height=size[1], width=size[0])
    except mujoco.FatalError as err:
        from mujoco.rendering.classic import gl_context

        backend = getattr(gl_context.GLContext, "__module__", "none")
        raise RenderError(f"no OpenGL context ({err}): expected the mujoco.egl backend "
                          f"(MUJOCO_GL=egl set before mujoco is first imported), got "
                          f"{backend}") from err
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
        renderer.scene.flags[flag] = 0
    return renderer
