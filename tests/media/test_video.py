"""Video: frame count and size of the mp4, the overlay really drawn, recording leaves the run alone.

Frame rule (testbed.render): a run of N control steps at stride = round(1 / (fps * dt)) gives
ceil(N / stride) frames, one per nominal time j * stride * dt < duration. For 1 s at 30 fps:
N = 1000, stride = 33, 31 frames.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from conftest import shortened
from controllers.registry import make_controller
from testbed.arm.model import ARM_PLANE_Z
from testbed.errors import RenderError, TestbedError
from testbed.media.render import (
    VideoRecorder,
    configure_ffmpeg,
    read_mp4,
    record_run,
    world_to_pixel,
    write_mp4,
)
from testbed.runner import simulate
from testbed.runner.plant import compile_scene
from testbed.scenarios import Scenario

SIZE = (640, 480)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    scenario = shortened("nominal", 1.0)
    path = tmp_path_factory.mktemp("video") / "nominal.mp4"
    result, info = record_run(scenario, "pd", seed=0, path=path, fps=30, size=SIZE)
    return scenario, result, info


def _state(scenario: Scenario) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = compile_scene(scenario)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("home").id)
    mujoco.mj_forward(model, data)
    return model, data


def test_mp4_has_the_expected_frame_count_and_size(recorded) -> None:
    scenario, result, info = recorded
    n_steps = len(result.log.t)
    assert n_steps == 1000
    stride = round(1 / (30 * 0.001))
    expected = math.ceil(n_steps / stride)
    assert (stride, expected) == (33, 31)
    assert info.n_frames == expected
    assert info.frame_period_s == pytest.approx(0.033)
    video, fps = read_mp4(info.path)
    assert video.shape == (expected, SIZE[1], SIZE[0], 3)
    assert video.dtype == np.uint8
    assert fps == pytest.approx(30.0)
    assert 0 < info.render_ms_median < info.run_wall_s * 1e3


def test_recording_does_not_change_the_trajectory(recorded) -> None:
    scenario, result, _ = recorded
    plain = simulate(scenario, make_controller("pd"), seed=0)
    np.testing.assert_array_equal(plain.log.q, result.log.q)
    np.testing.assert_array_equal(plain.log.u, result.log.u)


@pytest.mark.parametrize("orthographic", [True, False])
def test_obstacle_safety_ring_and_overlay_are_drawn(orthographic: bool) -> None:
    scenario = shortened("nominal", 1.0)
    model, data = _state(scenario)
    with VideoRecorder(size=SIZE, orthographic=orthographic) as recorder:
        for k in range(300):  # 0.3 s of trail while the arm is swept
            data.qpos[0] = model.keyframe("home").qpos[0] + 0.3 * k / 300
            recorder(model, data, k)
        bare = recorder.render(data, overlay=False).astype(int)
        drawn = recorder.render(data).astype(int)
        ox, oy = scenario.obstacle_centre
        rim = scenario.obstacle.radius + 0.5 * scenario.obstacle.safety_distance
        top, ring = np.round(recorder.project([[ox, oy, ARM_PLANE_Z + 0.1], [ox - rim, oy, 0.0]]))
        markers = recorder.project([data.site(f"ref_{i:02d}").xpos for i in range(36)])
    # The obstacle's top face is red where its centre projects.
    r, g, b = bare[int(top[1]), int(top[0])]
    assert r > 150 and r > g + 60 and r > b + 60
    # The safety ring, between the obstacle rim and R_o + d_s, tints the floor orange.
    r, g, b = bare[int(ring[1]), int(ring[0])]
    assert r > b + 40
    # The reference marker sites are drawn (green) where they project.
    rows, cols = np.round(markers[:, 1]).astype(int), np.round(markers[:, 0]).astype(int)
    marker_px = bare[rows, cols]
    assert np.mean(marker_px[:, 1] > marker_px[:, 0] + 30) > 0.8
    # The overlay adds the green reference polyline and the blue trail.
    changed = np.any(drawn != bare, axis=-1)
    green = (drawn[..., 1] > drawn[..., 0] + 40) & (drawn[..., 1] > drawn[..., 2] + 40)
    blue = (drawn[..., 2] > drawn[..., 0] + 60) & (drawn[..., 2] > drawn[..., 1] + 30)
    assert (green & changed).sum() > 200
    assert (blue & changed).sum() > 50
    assert recorder.dropped_geoms == 0


def test_orthographic_view_keeps_the_arm_plane_framing() -> None:
    """The orthographic frame maps the arm plane like the scene's perspective camera does."""
    model, data = _state(shortened("nominal", 1.0))
    points = np.array([[0.3, -0.4, ARM_PLANE_Z], [1.1, 0.3, ARM_PLANE_Z]])
    pixels = []
    for orthographic in (True, False):
        with VideoRecorder(size=SIZE, orthographic=orthographic) as recorder:
            recorder(model, data, 0)
            pixels.append(recorder.project(points))
    np.testing.assert_allclose(pixels[0], pixels[1], atol=0.5)
    np.testing.assert_allclose(
        pixels[1], world_to_pixel(model, data, "top", points, SIZE), atol=1e-9
    )


def test_overlay_is_capped_at_maxgeom() -> None:
    scenario = shortened("nominal", 1.0)
    model, data = _state(scenario)
    with VideoRecorder(size=(64, 48)) as recorder:
        recorder(model, data, 0)
        assert recorder.dropped_geoms == 0
        scene = recorder._renderer.scene
        recorder.render(data, overlay=False)
        budget, scene.maxgeom = scene.maxgeom, scene.ngeom + 5  # room for 5 segments only
        recorder.render(data)
        assert scene.ngeom == scene.maxgeom
        scene.maxgeom = budget
    assert recorder.dropped_geoms == 36 + 1 - 5  # reference (36) + trail (1) - room


def test_write_mp4_round_trip(tmp_path) -> None:
    frames = np.zeros((4, 48, 64, 3), dtype=np.uint8)
    frames[:, :, :32, 0] = 255
    path = write_mp4(list(frames), tmp_path / "sub" / "red.mp4", fps=10)
    video = read_mp4(path).frames
    assert video.shape == (4, 48, 64, 3)
    assert video[0, 24, 8, 0] > 200 and video[0, 24, 56, 0] < 50


def test_ffmpeg_is_the_bundled_binary_and_nothing_is_written(tmp_path, monkeypatch) -> None:
    """mediapy runs imageio-ffmpeg's own binary: no wrapper script in TMPDIR or anywhere."""
    import tempfile

    import imageio_ffmpeg
    import mediapy

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where a wrapper used to go
    configure_ffmpeg.cache_clear()
    exe = configure_ffmpeg()
    assert exe == imageio_ffmpeg.get_ffmpeg_exe() and mediapy._get_ffmpeg_path() == exe
    assert list(tmp_path.iterdir()) == []


def test_read_mp4_refuses_a_missing_or_broken_file(tmp_path) -> None:
    with pytest.raises(RenderError, match="no video at"):
        read_mp4(tmp_path / "none.mp4")
    (tmp_path / "broken.mp4").write_bytes(b"not a video")
    with pytest.raises(RenderError, match="FFmpeg could not read"):
        read_mp4(tmp_path / "broken.mp4")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": 0}, r"fps must be a number in \(0, 1000\].*got 0"),
        ({"fps": float("nan")}, r"fps must be .*got nan"),
        ({"fps": 2000}, r"got 2000"),
        ({"fps": "30"}, r"got '30'"),
        ({"size": (641, 480)}, r"size must be \(width, height\), two positive even ints.*641"),
        ({"size": (640,)}, r"size must be .*got \(640,\)"),
        ({"size": (640.0, 480)}, r"got \(640.0, 480\)"),
        ({"trail_s": -1.0}, r"trail_s must be a finite length >= 0.*-1.0"),
        ({"dt": 0.0}, r"dt must be a control period > 0 in seconds, got 0.0"),
    ],
)
def test_bad_video_arguments(kwargs, match) -> None:
    with pytest.raises(RenderError, match=match) as err:
        VideoRecorder(**kwargs)
    assert isinstance(err.value, ValueError) and isinstance(err.value, TestbedError)


def test_bad_camera_and_oversized_frame() -> None:
    model, data = _state(shortened("nominal", 1.0))
    with pytest.raises(RenderError, match=r"unknown camera 'side'; valid: \['top'\]"):
        VideoRecorder(camera="side")(model, data, 0)
    with pytest.raises(RenderError, match=r"offscreen buffer 1280 x 960 px, got 2000 x 960"):
        VideoRecorder(size=(2000, 960))(model, data, 0)


def test_closed_recorder_is_not_reused() -> None:
    model, data = _state(shortened("nominal", 1.0))
    recorder = VideoRecorder(size=(64, 48))
    recorder(model, data, 0)
    recorder.close()
    with pytest.raises(RenderError, match="closed; use a new VideoRecorder per run"):
        recorder(model, data, 1)
    with pytest.raises(RenderError, match="no renderer"):
        recorder.render(data)


def test_write_mp4_rejects_bad_frames(tmp_path) -> None:
    with pytest.raises(RenderError, match="at least one frame"):
        write_mp4([], tmp_path / "x.mp4")
    with pytest.raises(RenderError, match=r"\(height, width, 3\) RGB, got first \(48, 64\)"):
        write_mp4([np.zeros((48, 64), np.uint8)], tmp_path / "x.mp4")
    with pytest.raises(RenderError, match="fps must be"):
        write_mp4([np.zeros((48, 64, 3), np.uint8)], tmp_path / "x.mp4", fps=-1)
