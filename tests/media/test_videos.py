"""Videos: per-controller and side-by-side mp4s decode with the expected frame count and size.

Rule (testbed.videos): stride = round(1 / (fps * dt)); N control steps give ceil(N / stride)
frames; a side-by-side frame is n_panels * width wide and caption_px + height high. Here:
1 s (N = 1000), 30 fps (stride 33): 31 frames; panels 160 x 120, caption 36: 480 x 156.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import shortened
from testbed.errors import RenderError
from testbed.media.render import read_mp4, record_run
from testbed.media.videos import record_controllers, record_side_by_side
from testbed.runner.metrics import tracking_error

PANEL = (160, 120)
CAPTION = 36


@pytest.fixture(scope="module")
def scenario():
    return shortened("paper", 1.0)


@pytest.fixture(scope="module")
def side(scenario, tmp_path_factory):
    path = tmp_path_factory.mktemp("sbs") / "side.mp4"
    return record_side_by_side(scenario, path, seed=2, size=PANEL, caption_px=CAPTION)


def test_side_by_side_frame_count_and_size(side) -> None:
    n_steps = len(side.results["mu"].log.t)
    stride = round(1 / (30 * 1e-3))
    expected = math.ceil(n_steps / stride)
    assert (n_steps, stride, expected) == (1000, 33, 31)
    video = read_mp4(side.path).frames
    assert video.shape == (expected, CAPTION + PANEL[1], 3 * PANEL[0], 3)
    assert (side.n_frames, side.width, side.height) == (expected, 480, 156)
    assert side.names == ("dsa_mu", "mu_cbf", "mu")
    # the caption bar is light with dark text in every panel
    bars = video[:, :CAPTION].reshape(expected, CAPTION, 3, PANEL[0], 3)
    assert np.all(bars.mean(axis=(1, 3, 4)) > 200) and np.all(bars.min(axis=(1, 3, 4)) < 100)


def test_captions_are_the_logged_values(side) -> None:
    stride = 33
    for i, name in enumerate(side.names):
        log = side.results[name].log
        k = np.arange(side.n_frames) * stride + 1  # frame j shows the state after step j*stride
        t, h, err = side.captions[:, i].T
        np.testing.assert_allclose(t, log.t[k], atol=1e-12)
        np.testing.assert_allclose(h, log.h[k], atol=1e-12)
        np.testing.assert_allclose(err, tracking_error(log)[k], atol=1e-12)


def test_side_by_side_panel_matches_a_single_recording(side, scenario, tmp_path) -> None:
    _, info = record_run(scenario, "mu", seed=2, path=tmp_path / "mu.mp4", size=PANEL)
    alone = read_mp4(info.path).frames.astype(float)
    panel = read_mp4(side.path).frames[:, CAPTION:, 2 * PANEL[0]:].astype(float)
    assert alone.shape == panel.shape
    assert float(np.mean(np.abs(alone - panel))) < 2.0  # same pictures, up to H.264


def test_one_video_per_controller_with_fps_option(scenario, tmp_path) -> None:
    out = record_controllers(scenario, ["pd", "mu"], tmp_path, seed=0, fps=10, size=PANEL)
    assert set(out) == {"pd", "mu"}
    for name, (result, info) in out.items():
        assert info.path == tmp_path / f"paper_{name}.mp4"
        video = read_mp4(info.path).frames
        assert video.shape == (math.ceil(len(result.log.t) / 100), PANEL[1], PANEL[0], 3) == (
            10, 120, 160, 3)


@pytest.mark.parametrize("kwargs, match", [
    ({"caption_px": 7}, "caption_px must be an even int"),
    ({"names": ()}, "at least one controller"),
    ({"names": ("mu", "mu")}, "must be distinct"),
    ({"size": (161, 120)}, "two positive even ints"),
])
def test_bad_arguments(kwargs, match, scenario, tmp_path) -> None:
    with pytest.raises(RenderError, match=match):
        record_side_by_side(scenario, tmp_path / "x.mp4", **kwargs)
