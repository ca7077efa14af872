"""mp4 encoding: mediapy pointed at imageio-ffmpeg's FFmpeg, streaming writers, frame checks.

:func:`configure_ffmpeg` makes mediapy run the FFmpeg binary bundled with ``imageio-ffmpeg``
(through a small sh wrapper for FFmpeg >= 9, which removed the ``-vsync`` option mediapy still
passes). :func:`open_video_writer` opens a streaming H.264 writer and :func:`write_mp4` writes
a list of frames in one call. :func:`check_fps` and :func:`check_size` validate the frame rate
and the frame size shared by every writer of :mod:`testbed.media`.
"""

from __future__ import annotations

import functools
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed.errors import RenderError

Frame = NDArray[np.uint8]

#: Playback frame rate of the videos [1/s].
DEFAULT_FPS = 30.0


def check_fps(fps: float, fps_max: float) -> None:
    """Raise :class:`RenderError` unless ``fps`` is a number in (0, ``fps_max``] [1/s]."""
    number = isinstance(fps, (int, float, np.number)) and not isinstance(fps, bool)
    if not (number and math.isfinite(fps) and 0 < fps <= fps_max):
        raise RenderError(f"fps must be a number in (0, {fps_max:g}] frames per second (at most "
                          f"one frame per control step), got {fps!r}")


def check_size(size: tuple[int, int]) -> None:
    """Raise :class:`RenderError` unless ``size`` is (width, height), two positive even ints."""
    if (not isinstance(size, (tuple, list)) or len(size) != 2
            or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                       and v > 0 and v % 2 == 0 for v in size)):
        raise RenderError(f"size must be (width, height), two positive even ints in pixels "
                          f"(H.264 needs even sizes), got {size!r}")


_VSYNC_SHIM = """#!/bin/sh
# Written by testbed.render: mediapy 1.2.7 passes -vsync, which FFmpeg 9 removed
# (google/mediapy PR #88); pass it on as -fps_mode (FFmpeg >= 5.1) to the real binary.
n=$#
while [ "$n" -gt 0 ]; do
  a=$1; shift; n=$((n - 1))
  if [ "$a" = "-vsync" ] && [ "$n" -gt 0 ]; then
    v=$1; shift; n=$((n - 1))
    case "$v" in 0) v=passthrough;; 1) v=cfr;; 2) v=vfr;; esac
    set -- "$@" -fps_mode "$v"
  else
    set -- "$@" "$a"
  fi
done
exec '{exe}' "$@"
"""


@functools.cache
def configure_ffmpeg() -> str:
    """Point mediapy at imageio-ffmpeg's bundled binary; return the path mediapy will run.

    With FFmpeg >= 9 (imageio-ffmpeg 0.8.2 bundles 9.0.2) mediapy's ``read_video`` fails on
    the removed ``-vsync`` option, so mediapy gets a small sh wrapper that rewrites it.
    Call this before ``mediapy.read_video``; :func:`write_mp4` and the recorder call it.
    """
    import imageio_ffmpeg
    import mediapy

    exe = imageio_ffmpeg.get_ffmpeg_exe()
    major = re.match(r"n?(\d+)\.", imageio_ffmpeg.get_ffmpeg_version())
    if major is not None and int(major.group(1)) >= 9 and "'" not in exe:
        folder = Path(tempfile.gettempdir()) / f"dsamu-testbed-ffmpeg-{os.getuid()}"
        folder.mkdir(exist_ok=True)
        shim, text = folder / "ffmpeg", _VSYNC_SHIM.format(exe=exe)
        if not shim.is_file() or shim.read_text() != text:
            tmp = folder / f"ffmpeg.{os.getpid()}.tmp"
            tmp.write_text(text)
            tmp.chmod(0o755)
            os.replace(tmp, shim)  # atomic: concurrent processes never see half a file
        exe = str(shim)
    mediapy.set_ffmpeg(exe)
    return exe


def open_video_writer(path: Path, size: tuple[int, int], fps: float) -> Any:
    """An entered ``mediapy.VideoWriter`` for ``size`` = (width, height) [px] frames at ``fps``.

    The caller finishes the file with ``writer.__exit__(None, None, None)``.
    """
    import mediapy

    configure_ffmpeg()
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = mediapy.VideoWriter(path, (size[1], size[0]), fps=fps)
    writer.__enter__()
    return writer


def write_mp4(frames: list[Frame] | NDArray, path: str | Path, fps: float = DEFAULT_FPS) -> Path:
    """Write RGB frames, each (height, width, 3) uint8, to an H.264 mp4 at ``fps`` [1/s]."""
    if len(frames) == 0:
        raise RenderError("write_mp4 needs at least one frame, got none")
    shape = np.shape(frames[0])
    if len(shape) != 3 or shape[2] != 3 or any(np.shape(f) != shape for f in frames):
        raise RenderError(f"frames must all be (height, width, 3) RGB, got first {shape}")
    check_fps(fps, math.inf)
    check_size((shape[1], shape[0]))
    path = Path(path)
    writer = open_video_writer(path, (shape[1], shape[0]), fps)
    try:
        for frame in frames:
            writer.add_image(np.asarray(frame, dtype=np.uint8))
    finally:
        writer.__exit__(None, None, None)
    return path
