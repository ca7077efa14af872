"""Headless rendering from the library: importing the renderer picks EGL with no display."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: The README's order: the runner (and so MuJoCo) first, the renderer after it.
SNIPPET = """
import testbed.runner, mujoco
import mujoco.rendering.classic.gl_context as gl
assert gl.GLContext.__module__ == "mujoco.glfw", gl.GLContext  # MuJoCo's own default
from testbed.media.render import VideoRecorder
assert gl.GLContext.__module__ == "mujoco.egl", gl.GLContext
model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
renderer = mujoco.Renderer(model, 32, 32)
renderer.update_scene(mujoco.MjData(model))
print(renderer.render().shape)
"""


def _headless_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}


def test_importing_the_renderer_after_mujoco_picks_egl_without_a_warning() -> None:
    proc = subprocess.run([sys.executable, "-W", "always", "-c", SNIPPET], cwd=ROOT,
                          env=_headless_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "(32, 32, 3)"
    assert "GLFW" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr


def test_a_users_own_mujoco_gl_is_kept() -> None:
    code = ("import mujoco, testbed.offscreen as o; import mujoco.rendering.classic.gl_context "
            "as gl; print(o._switched, gl.GLContext.__module__)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={**_headless_env(), "MUJOCO_GL": "osmesa"}, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == "False"
