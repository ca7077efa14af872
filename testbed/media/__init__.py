"""Rendering and videos, offscreen (EGL: :mod:`testbed.offscreen`)."""

import testbed.offscreen  # noqa: F401
