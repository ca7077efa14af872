"""Videos of the comparison: one mp4 per controller, and a side-by-side mp4 with captions.

:func:`record_controllers` writes one :func:`testbed.media.render.record_run` video per controller.
:func:`record_side_by_side` runs each controller on the same scenario and seed with a cheap
pose tap as ``frame_callback`` (the joint angles after every control step), then replays the
poses through one :class:`~testbed.media.render.VideoRecorder` per panel, stepped in lockstep with
the same step indices as in a live recording, so each panel shows exactly what ``record_run``
would. Above each panel a caption bar gives the controller name, t, h and the tracking error of
the pose shown. Frames are streamed into the mp4, never held in memory.

Frame rule (side-by-side): with ``stride = round(1 / (fps * dt))`` and N the control steps of
the longest run, the video has ceil(N / stride) frames; frame j shows every run after step
k = j * stride, at t = (k + 1) dt (a run that ended earlier stays on its last pose). A frame is
``n_panels * width`` px wide and ``caption_px + height`` px high, for panels of
``size = (width, height)``: 3 x 640 = 1920 by 36 + 480 = 516 px with the defaults.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mediapy
import mujoco
import numpy as np
from numpy.typing import NDArray

from controllers.base import Controller
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.errors import RenderError
from testbed.media.render import VideoInfo, VideoRecorder, configure_ffmpeg, record_run
from testbed.runner import simulate
from testbed.runner.log import RunResult
from testbed.runner.plant import compile_scene
from testbed.scenarios import Scenario
from testbed.scenarios.names import plain_name

#: The controllers of the side-by-side video (Figs. 4-6).
SIDE_BY_SIDE: tuple[str, ...] = ("dsa_mu", "mu_cbf", "mu")
_DEFAULT_FPS = 30.0
_DEFAULT_SIZE: tuple[int, int] = (640, 480)
#: Height of the caption bar above each panel [px] (even, for H.264).
_DEFAULT_CAPTION_PX = 36
_CAPTION_BG, _CAPTION_FG, _CAPTION_BAD = (250, 250, 250), (20, 20, 20), (200, 30, 30)
_MM = 1e3


@dataclass(frozen=True)
class SideBySideInfo:
    """What :func:`record_side_by_side` wrote.

    Attributes
    ----------
    path : Path
        The mp4.
    names : tuple of str
        Controller of each panel, left to right.
    results : dict
        {name: RunResult} of the runs shown.
    n_frames : int
        Frames written.
    width, height : int
        Frame size [px]: ``n_panels * panel_size[0]`` by ``caption_px + panel_size[1]``.
    panel_size : tuple of 2 int
        (width, height) of one rendered panel [px].
    caption_px : int
        Height of the caption bar [px].
    fps : float
        Playback frame rate [1/s].
    frame_period_s : float
        Simulated time between frames, stride * dt [s].
    captions : array, shape (n_frames, n_panels, 3)
        What each caption says: t [s], h [m] (true obstacle) and ||p_e - p_ref|| [m].
    render_ms_median : float
        Median time to make one whole frame (all panels, captions, composition) [ms].
    panel_render_ms_median : float
        Median time to render one panel (scene update, overlay, readback) [ms].
    wall_s : float
        Wall time of the whole call: runs, rendering and encoding [s].

    """

    path: Path
    names: tuple[str, ...]
    results: dict[str, RunResult]
    n_frames: int
    width: int
    height: int
    panel_size: tuple[int, int]
    caption_px: int
    fps: float
    frame_period_s: float
    captions: NDArray[np.float64]
    render_ms_median: float
    panel_render_ms_median: float
    wall_s: float


class _PoseTap:
    """``frame_callback`` keeping ``qpos`` after every control step [rad], shape (N, 3)."""

    def __init__(self) -> None:
        self.q: list[NDArray[np.float64]] = []

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData, k: int) -> None:
        self.q.append(data.qpos.copy())


def record_controllers(scenario: Scenario, names: Sequence[str], out_dir: str | Path, *,
                       seed: int = 0, fps: float = _DEFAULT_FPS,
                       size: tuple[int, int] = _DEFAULT_SIZE
                       ) -> dict[str, tuple[RunResult, VideoInfo]]:
    """One mp4 per controller, ``out_dir/SCENARIO_NAME.mp4``, via :func:`record_run`.

    Frames follow :mod:`testbed.media.render`'s rule: ceil(N / stride) for N control steps.
    """
    out = Path(out_dir)
    return {name: record_run(scenario, name, seed,
                             out / plain_name(f"{scenario.name}_{name}.mp4", "run.mp4"),
                             fps=fps, size=size) for name in names}


def _font(caption_px: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=max(8, round(0.5 * caption_px)))
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def _caption(width: int, caption_px: int, name: str, t: float, h: float, err: float,
             font: Any) -> NDArray[np.uint8]:
    """A (caption_px, width, 3) RGB bar: name, t [s], h [mm] (red when < 0), error [mm]."""
    from PIL import Image, ImageDraw

    bar = Image.new("RGB", (width, caption_px), _CAPTION_BG)
    draw = ImageDraw.Draw(bar)
    y = caption_px // 2
    head = f"{name}   t = {t:5.2f} s   "
    draw.text((6, y), head, fill=_CAPTION_FG, font=font, anchor="lm")
    x = 6 + draw.textlength(head, font=font)
    draw.text((x, y), f"h = {_MM * h:+6.1f} mm", fill=_CAPTION_BAD if h < 0 else _CAPTION_FG,
              font=font, anchor="lm")
    x += draw.textlength("h = +000.0 mm   ", font=font)
    draw.text((x, y), f"e = {_MM * err:5.1f} mm", fill=_CAPTION_FG, font=font, anchor="lm")
    return np.asarray(bar, dtype=np.uint8)


def _check(caption_px: int, names: Sequence[object]) -> None:
    if not (isinstance(caption_px, int) and caption_px >= 0 and caption_px % 2 == 0):
        raise RenderError(f"caption_px must be an even int >= 0 in pixels (H.264 needs even "
                          f"sizes), got {caption_px!r}")
    if not names:
        raise RenderError("record_side_by_side needs at least one controller, got none")


def record_side_by_side(scenario: Scenario, path: str | Path,
                        names: Sequence[str | Controller] = SIDE_BY_SIDE, *, seed: int = 0,
                        fps: float = _DEFAULT_FPS, size: tuple[int, int] = _DEFAULT_SIZE,
                        caption_px: int = _DEFAULT_CAPTION_PX) -> SideBySideInfo:
    """Run ``names`` on ``scenario`` with ``seed`` and write them side by side to ``path``.

    Parameters
    ----------
    scenario : Scenario
        The experiment (the same for every panel).
    path : str or Path
        Output mp4.
    names : sequence of str or Controller
        Controllers, left to right (registry names, ``.npz`` paths or instances).
    seed : int
        Realization seed, shared by all panels.
    fps : float
        Frame rate [1/s]; one frame every round(1 / (fps * dt)) control steps.
    size : tuple of 2 int
        (width, height) of one panel [px], even.
    caption_px : int
        Height of the caption bar above each panel [px], even; 0 for none.

    Returns
    -------
    SideBySideInfo
        Frame count, sizes, the captions written and the runs.

    """
    _check(caption_px, names)
    start = time.perf_counter()
    results, poses = _run_poses(scenario, names, seed)
    recorders = [VideoRecorder(fps=fps, size=size) for _ in poses]  # validates fps and size
    try:
        captions, frame_s = _write_frames(scenario, path, tuple(results), poses, recorders,
                                          size, caption_px, fps)
    finally:
        for rec in recorders:
            rec.close()
    panel_s = [s for rec in recorders for s in rec.render_s]
    return SideBySideInfo(
        path=Path(path), names=tuple(results), results=results, n_frames=len(captions),
        width=size[0] * len(poses), height=caption_px + size[1], panel_size=(size[0], size[1]),
        caption_px=caption_px, fps=float(fps),
        frame_period_s=recorders[0].stride * CONTROL_PERIOD_S, captions=np.array(captions),
        render_ms_median=1e3 * float(np.median(frame_s)) if frame_s else math.nan,
        panel_render_ms_median=1e3 * float(np.median(panel_s)) if panel_s else math.nan,
        wall_s=time.perf_counter() - start)


def _run_poses(scenario: Scenario, names: Sequence[str | Controller], seed: int
               ) -> tuple[dict[str, RunResult], list[NDArray[np.float64]]]:
    """Run each controller with a :class:`_PoseTap`: {name: RunResult} and the poses per run."""
    from controllers.registry import make_controller

    results: dict[str, RunResult] = {}
    poses: list[NDArray[np.float64]] = []
    for entry in names:
        controller = make_controller(entry) if isinstance(entry, str) else entry
        tap = _PoseTap()
        result = simulate(scenario, controller, seed, frame_callback=tap)
        results[result.controller] = result
        poses.append(np.array(tap.q))
    if len(results) != len(poses):
        raise RenderError(f"controller names must be distinct, got {[str(n) for n in names]}")
    return results, poses


def _write_frames(scenario: Scenario, path: str | Path, labels: tuple[str, ...],
                  poses: list[NDArray[np.float64]], recorders: list[VideoRecorder],
                  size: tuple[int, int], caption_px: int, fps: float
                  ) -> tuple[list[NDArray[np.float64]], list[float]]:
    """Replay ``poses`` through ``recorders`` in lockstep and stream the frames to ``path``.

    Returns the caption values of each frame, (n_panels, 3): t [s], h [m], error [m], and the
    wall time of each frame [s].
    """
    dt, stride = CONTROL_PERIOD_S, recorders[0].stride
    n_steps = max(len(q) for q in poses)
    traj = sample_trajectory(scenario.path, dt, n_steps * dt)
    barrier = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    model = compile_scene(scenario)
    datas = [mujoco.MjData(model) for _ in poses]
    font = _font(caption_px)
    width, height = size[0] * len(poses), caption_px + size[1]
    captions: list[NDArray[np.float64]] = []
    frame_s: list[float] = []
    frame = np.empty((height, width, 3), dtype=np.uint8)
    configure_ffmpeg()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with mediapy.VideoWriter(path, (height, width), fps=fps) as writer:
        for k in range(n_steps):
            tic = time.perf_counter()
            shot = k % stride == 0
            row = np.empty((len(poses), 3))
            for i, (rec, data, q) in enumerate(zip(recorders, datas, poses, strict=True)):
                data.qpos[:] = q[min(k, len(q) - 1)]
                rec(model, data, k)
                if not shot:
                    continue
                kk = min(k, len(q) - 1)
                err = float(np.linalg.norm(forward_kinematics(q[kk]) - traj.p[kk + 1]))
                row[i] = ((kk + 1) * dt, float(barrier.h(q[kk])), err)
                cols = slice(i * size[0], (i + 1) * size[0])
                frame[caption_px:, cols] = rec.frames.pop()
                if caption_px:
                    t, h, e = (float(v) for v in row[i])
                    frame[:caption_px, cols] = _caption(size[0], caption_px, labels[i],
                                                        t, h, e, font)
            if shot:
                writer.add_image(frame)
                captions.append(row)
                frame_s.append(time.perf_counter() - tic)
    return captions, frame_s
