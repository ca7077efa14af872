"""Offscreen rendering: ``MUJOCO_GL=egl`` unless the user set it, before MuJoCo is imported.

The one place the variable is set. MuJoCo picks its GL backend when ``mujoco`` is first
imported, so whoever renders (the command line, :mod:`testbed.media`, :mod:`testbed.envs`)
imports this module before anything imports MuJoCo. EGL with Mesa works without a GPU or a
display; the arm and the controllers import MuJoCo without it and set nothing.

A library user may import MuJoCo first (``from testbed.runner import simulate`` does), and then
MuJoCo, seeing no ``MUJOCO_GL``, has chosen GLFW, which warns and fails on a machine with no
display. Importing this module then (importing the renderer, :mod:`testbed.media`, does) picks
EGL the way the command line does: with no ``DISPLAY`` or ``WAYLAND_DISPLAY`` and no
``MUJOCO_GL`` of the user's, MuJoCo's GL context becomes ``mujoco.egl``'s
(:func:`use_egl_if_headless`), with no warning. A user's own ``MUJOCO_GL`` is always kept.
"""

import os
import sys

#: MuJoCo's module that holds the GL context class its renderer opens.
_GL_MODULE = "mujoco.rendering.classic.gl_context"


def headless() -> bool:
    """True when no display is present (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set)."""
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def use_egl_if_headless() -> bool:
    """Point an already imported MuJoCo at EGL if it defaulted to GLFW with no display.

    Returns True when it switched. Nothing changes when MuJoCo is not imported yet (the
    variable below does the job), when the user set ``MUJOCO_GL`` before MuJoCo saw it, or
    when a display is present.
    """
    gl = sys.modules.get(_GL_MODULE)
    if gl is None or getattr(gl, "_MUJOCO_GL", None) != "" or not headless():
        return False
    from mujoco.egl import GLContext

    gl.GLContext = GLContext  # type: ignore[attr-defined]
    mujoco = sys.modules.get("mujoco")
    if mujoco is not None and hasattr(mujoco, "GLContext"):
        mujoco.GLContext = GLContext  # type: ignore[attr-defined]
    return True


_switched = use_egl_if_headless()
os.environ.setdefault("MUJOCO_GL", "egl")
