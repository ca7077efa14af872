"""Rendering and videos (offscreen EGL: ``MUJOCO_GL=egl`` is set here unless already set)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
