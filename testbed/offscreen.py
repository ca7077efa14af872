"""Offscreen rendering: ``MUJOCO_GL=egl`` unless the user set it, before MuJoCo is imported.

The one place the variable is set. MuJoCo picks its GL backend when ``mujoco`` is first
imported, so whoever renders (the command line, :mod:`testbed.media`, :mod:`testbed.envs`)
imports this module before anything imports MuJoCo. EGL with Mesa works without a GPU or a
display; the arm and the controllers import MuJoCo without it and set nothing.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
