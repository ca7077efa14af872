"""Offscreen video of a run: EGL rendering, scene overlays, mp4 through mediapy.

:class:`VideoRecorder` is a ``frame_callback`` for :func:`testbed.runner.simulate`. Every
``stride = round(1 / (fps * dt))`` control steps it renders camera ``top`` with
``mujoco.Renderer`` (EGL: no display and no GPU needed, Mesa llvmpipe works) and draws into the
scene the reference circle (a closed polyline through the ``ref_XX`` marker sites) and the
end-effector trail (the last ``trail_s`` seconds, sampled every 25 ms). The obstacle and its
safety ring R_o + d_s are scene geoms (group 2), kept visible. The recorder renders from its own
model copy and MjData (kinematics of the plant's ``qpos``), so recording never touches the run.

Frame rule: frame j is taken after control step k = j * stride and shows the state at the end
of that step, t = (k + 1) dt. A run of N control steps gives ceil(N / stride) frames, one per
nominal time j * stride * dt < duration: a 1 s run at 30 fps (stride 33) gives 31 frames,
nominally t = 0, 0.033, ..., 0.990 s (each shown 1 ms late). Played back at ``fps``, the video
runs at 1 / (fps * stride * dt) = 1.0101 x real time for these defaults.

Shadows, reflections and multisampling are off: on a CPU they cost most of the frame time
(docs/rendering.md has the numbers).

Encoding and reading back (:func:`configure_ffmpeg`, :func:`write_mp4`, :func:`read_mp4`) are in
:mod:`testbed.media.encode`, the overlay drawing (:func:`world_to_pixel`) in
:mod:`testbed.media.overlay`, both re-exported here; the render-only model copy and the GL
context are in :mod:`testbed.media.scene`.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

import testbed.offscreen  # noqa: F401, I001  (before MuJoCo is imported)
from controllers.base import Controller
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.errors import RenderError
from testbed.media.encode import (
    DEFAULT_FPS,
    Frame,
    check_fps,
    check_size,
    configure_ffmpeg,
    open_video_writer,
    read_mp4,
    write_mp4,
)
from testbed.media.overlay import (
    REFERENCE_RGBA,
    TRAIL_RGBA,
    add_polyline,
    reference_ring,
    trail_points,
    world_to_pixel,
)
from testbed.media.scene import open_renderer, render_copy
from testbed.runner import simulate
from testbed.runner.log import RunResult
from testbed.runner.plant import compile_scene
from testbed.scenarios import Scenario

__all__ = [
    "Frame", "VideoInfo", "VideoRecorder", "configure_ffmpeg", "read_mp4", "record_run",
    "render_time_per_frame", "world_to_pixel", "write_mp4",
]

_DEFAULT_FPS = DEFAULT_FPS
_DEFAULT_SIZE: tuple[int, int] = (640, 480)
_DEFAULT_CAMERA = "top"
#: Length of the end-effector trail [s] and its sampling period [s]: 120 segments of <= 4 mm
#: at the reference speed (one mjGEOM_LINE each: ~0.01 ms per line on llvmpipe, a capsule ~0.2).
_DEFAULT_TRAIL_S = 3.0
_TRAIL_PERIOD_S = 0.025


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`record_run` wrote: the mp4 ``path``, ``n_frames``, ``width`` and ``height``
    [px], playback ``fps`` [1/s], ``frame_period_s`` (simulated time between frames, stride * dt
    [s]), ``render_ms_median`` (one frame [ms]) and ``run_wall_s`` (the recorded run, rendering
    and encoding included [s]).
    """  # noqa: D205, D209

    path: Path
    n_frames: int
    width: int
    height: int
    fps: float
    frame_period_s: float
    render_ms_median: float
    run_wall_s: float


class VideoRecorder:
    """Renders frames of one run; use as ``simulate(..., frame_callback=recorder)``.

    Parameters
    ----------
    fps : float
        Frame rate [1/s]; frames are captured every ``stride = round(1 / (fps * dt))`` steps.
    size : tuple of 2 int
        (width, height) [px], even, at most the model's offscreen buffer (1280 x 960).
    camera : str
        Camera name in the scene.
    dt : float
        Control period [s] (the interval between callback calls), > 0.
    trail_s : float
        Length of the end-effector trail [s]; 0 draws none.
    reference : array, shape (N, 3), optional
        Polyline of the reference path in world coordinates [m]; by default the closed
        polyline through the scene's ``ref_XX`` marker sites.
    overlay : bool
        Draw the reference and trail polylines.
    orthographic : bool
        Render the camera orthographically, framed as the scene's perspective camera frames the
        plane through ``model.stat.center``: the safety ring (on the floor), the obstacle's top
        and the paths (in the arm plane) then line up, so an entry into h < 0 reads right.
    textures : bool
        Keep the floor's checker texture; off by default, because sampling it costs llvmpipe
        ~5 ms of CPU per 640 x 480 frame (the floor is then plain grey).
    path : str or Path, optional
        Stream frames into this mp4 as they are rendered (nothing is kept in memory);
        otherwise frames are kept in :attr:`frames`. Call :meth:`close` at the end.

    """

    def __init__(self, *, fps: float = _DEFAULT_FPS, size: tuple[int, int] = _DEFAULT_SIZE,
                 camera: str = _DEFAULT_CAMERA, dt: float = CONTROL_PERIOD_S,
                 trail_s: float = _DEFAULT_TRAIL_S, reference: ArrayLike | None = None,
                 overlay: bool = True, orthographic: bool = True, textures: bool = False,
                 path: str | Path | None = None) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise RenderError(f"dt must be a control period > 0 in seconds, got {dt!r}")
        check_fps(fps, 1 / dt)
        check_size(size)
        self.stride = max(1, round(1 / (fps * dt)))
        if not (math.isfinite(trail_s) and trail_s >= 0):
            raise RenderError(f"trail_s must be a finite length >= 0 in seconds, got {trail_s!r}")
        self.fps, self.size, self.camera, self.dt = fps, (size[0], size[1]), camera, dt
        self.overlay, self.orthographic, self.textures = overlay, orthographic, textures
        self.frame_period_s = self.stride * dt
        self._trail_every = max(1, round(_TRAIL_PERIOD_S / dt))
        self._trail: collections.deque[NDArray] = collections.deque(  # joint angles [rad]
            maxlen=max(1, round(trail_s / (self._trail_every * dt))) if trail_s > 0 else 1)
        self._trail_on = trail_s > 0
        self._reference = None if reference is None else np.asarray(reference, dtype=float)
        self.frames: list[Frame] = []
        self.n_frames = 0
        self.render_s: list[float] = []
        self.dropped_geoms = 0
        self._path = None if path is None else Path(path)
        self._writer: Any = None
        self._renderer: mujoco.Renderer | None = None
        self._closed = False

    def _attach(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        try:
            self._camera_id = model.camera(self.camera).id
        except KeyError:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise RenderError(f"unknown camera {self.camera!r}; valid: {names}") from None
        width, height = self.size
        buf = model.vis.global_
        if width > buf.offwidth or height > buf.offheight:
            raise RenderError(f"size must fit the offscreen buffer {buf.offwidth} x "
                              f"{buf.offheight} px, got {width} x {height}")
        self._model, self._data = render_copy(model, data, self._camera_id,
                                               textures=self.textures,
                                               orthographic=self.orthographic)
        self._renderer = open_renderer(self._model, self.size)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[2] = 1  # visual geoms: arm, obstacle, safety ring
        self._option.sitegroup[1] = 1  # reference marker sites
        if self._reference is None:
            self._reference = reference_ring(self._model, self._data)
        if self._path is not None:
            self._writer = open_video_writer(self._path, self.size, self.fps)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, k: int) -> None:
        """Record after control step ``k``: a trail sample every 25 ms, a frame every stride."""
        if self._renderer is None:
            if self._closed:
                raise RenderError("this recorder is closed; use a new VideoRecorder per run")
            self._attach(model, data)
        if self._trail_on and k % self._trail_every == 0:
            self._trail.append(data.qpos.copy())
        if k % self.stride == 0:
            frame = self.render(data)
            self.n_frames += 1
            if self._writer is not None:
                self._writer.add_image(frame)
            else:
                self.frames.append(frame)

    def _attached(self) -> mujoco.Renderer:
        if self._renderer is None:
            raise RenderError("the recorder has no renderer: call it as a frame callback first "
                              "(it attaches to the model of its first call), and before close()")
        return self._renderer

    def project(self, points: ArrayLike) -> NDArray:
        """(column, row) pixels of world points [m], shape (N, 3), in this recorder's frames."""
        self._attached()
        return world_to_pixel(self._model, self._data, self.camera, points, self.size)

    def render(self, data: mujoco.MjData, overlay: bool | None = None) -> Frame:
        """Render the state ``data.qpos`` (with the overlay unless ``overlay`` is False)."""
        renderer = self._attached()
        start = time.perf_counter()
        own = self._data
        own.qpos[:] = data.qpos
        mujoco.mj_kinematics(self._model, own)
        mujoco.mj_camlight(self._model, own)
        renderer.update_scene(own, self._camera_id, self._option)
        if self.overlay if overlay is None else overlay:
            scene = renderer.scene
            assert self._reference is not None
            self.dropped_geoms += add_polyline(scene, self._reference, REFERENCE_RGBA)
            if self._trail_on and self._trail:
                trail = trail_points(np.array([*self._trail, own.qpos]))
                self.dropped_geoms += add_polyline(scene, trail, TRAIL_RGBA, fade=True)
        frame = renderer.render()
        self.render_s.append(time.perf_counter() - start)
        return frame

    def close(self) -> None:
        """Finish the mp4 (when streaming) and free the GL context."""
        if self._writer is not None:
            self._writer.__exit__(None, None, None)
            self._writer = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._closed = True

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def record_run(scenario: Scenario, controller: Controller | str, seed: int = 0,
               path: str | Path = "run.mp4", fps: float = _DEFAULT_FPS,
               size: tuple[int, int] = _DEFAULT_SIZE) -> tuple[RunResult, VideoInfo]:
    """Simulate ``scenario`` with ``controller`` and stream a video of it to ``path``."""
    if isinstance(controller, str):
        from controllers.registry import make_controller

        controller = make_controller(controller)
    start = time.perf_counter()
    with VideoRecorder(fps=fps, size=size, path=path) as recorder:
        result = simulate(scenario, controller, seed, frame_callback=recorder)
    info = VideoInfo(path=Path(path), n_frames=recorder.n_frames, width=size[0], height=size[1],
                     fps=float(fps), frame_period_s=recorder.frame_period_s,
                     render_ms_median=1e3 * float(np.median(recorder.render_s))
                     if recorder.render_s else math.nan,
                     run_wall_s=time.perf_counter() - start)
    return result, info


def render_time_per_frame(scenario: Scenario | None = None, *,
                          size: tuple[int, int] = _DEFAULT_SIZE, n_frames: int = 60,
                          warmup: int = 5, overlay: bool = True) -> float:
    """Median wall time to render one frame [ms] (scene update, overlay, readback).

    The arm follows the reference of ``scenario`` (default ``nominal``) kinematically; timing
    starts once the 3 s trail is full, after ``warmup`` more frames.
    """
    if scenario is None:
        from testbed.scenarios import SCENARIOS

        scenario = SCENARIOS.get("nominal")
    model = compile_scene(scenario)
    data = mujoco.MjData(model)
    recorder = VideoRecorder(size=size, overlay=overlay)
    fill = round(_DEFAULT_TRAIL_S / CONTROL_PERIOD_S)  # steps until the trail is full
    skip = -(-fill // recorder.stride) + warmup  # frames rendered before timing starts
    n_steps = fill + (n_frames + warmup) * recorder.stride
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, n_steps * CONTROL_PERIOD_S)
    with recorder:
        for k in range(n_steps):
            data.qpos[:] = traj.q[k]
            recorder(model, data, k)
            recorder.frames.clear()
    return 1e3 * float(np.median(recorder.render_s[skip:]))
