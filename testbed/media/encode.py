"""mp4 files: mediapy pointed at imageio-ffmpeg's FFmpeg, streaming writers, reading back.

:func:`configure_ffmpeg` hands mediapy the FFmpeg binary bundled with ``imageio-ffmpeg``.
:func:`open_video_writer` opens a streaming H.264 writer and :func:`write_mp4` writes a list of
frames in one call; :func:`read_mp4` reads a video back (through imageio-ffmpeg: mediapy's
reader passes ``-vsync``, which FFmpeg >= 9 removed). :func:`check_fps` and :func:`check_size`
validate the frame rate and the frame size shared by every writer of :mod:`testbed.media`.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any, NamedTuple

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


@functools.cache
def configure_ffmpeg() -> str:
    """Point mediapy at imageio-ffmpeg's bundled FFmpeg; return the binary's path.

    mediapy then writes with that binary (:func:`open_video_writer`, :func:`write_mp4` and the
    recorder call this). Nothing is written anywhere: the path is handed over as it is.
    Reading is :func:`read_mp4`'s, not ``mediapy.read_video``'s: mediapy 1.2.7 passes
    ``-vsync``, which FFmpeg >= 9 (imageio-ffmpeg 0.8.2 bundles 9.0.2) no longer accepts.
    """
    import imageio_ffmpeg
    import mediapy

    exe = str(imageio_ffmpeg.get_ffmpeg_exe())
    mediapy.set_ffmpeg(exe)
    return exe


class Video(NamedTuple):
    """A video read back: its frames and the frame rate its header states."""

    frames: NDArray[np.uint8]
    """Shape (n_frames, height, width, 3), RGB."""
    fps: float
    """Frame rate [1/s] (0 when the header gives none)."""


def read_mp4(path: str | Path) -> Video:
    """Every frame of a video, (n_frames, height, width, 3) RGB uint8, and its frame rate.

    Decoded with imageio-ffmpeg's bundled FFmpeg (``imageio_ffmpeg.read_frames``), one frame
    per stored frame (``-fps_mode vfr``, as mediapy reads: none duplicated or dropped).

    Raises
    ------
    RenderError
        The file is missing or FFmpeg cannot read it.

    """
    import imageio_ffmpeg

    path = Path(path)
    if not path.is_file():
        raise RenderError(f"no video at {path}")
    try:
        reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24",
                                            output_params=["-fps_mode", "vfr"])
        meta = next(reader)
        width, height = meta["size"]
        frames = [np.frombuffer(frame, dtype=np.uint8).reshape(height, width, 3)
                  for frame in reader]
    except (OSError, RuntimeError, StopIteration) as exc:
        raise RenderError(f"{path}: FFmpeg could not read the video ({exc})") from exc
    stacked = np.stack(frames) if frames else np.empty((0, height, width, 3), dtype=np.uint8)
    return Video(stacked, float(meta.get("fps") or 0.0))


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
