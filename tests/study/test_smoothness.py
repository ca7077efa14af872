"""Noise-free, obstacle-window command measures: the variant changes only the noise, the window
measures agree with the runner's, and the CBF filter's correction shows up in them."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import shortened
from controllers.registry import make_controller
from testbed.runner import simulate
from testbed.study.compare.smoothness import (
    matched_margins,
    noise_free,
    smoothness,
    window_commands,
)


@pytest.fixture(scope="module")
def scenario():
    return shortened("paper", 2.6)  # the obstacle arc (about 1.5-2.5 s) is inside


def test_the_noise_free_variant_changes_only_the_sensor_noise(scenario) -> None:
    quiet = noise_free(scenario)
    assert quiet.noise.q_std == quiet.noise.qdot_std == 0.0 and scenario.noise.q_std > 0
    assert dataclasses.replace(quiet, noise=scenario.noise, name=scenario.name) == scenario


def test_window_measures_agree_with_the_runner_and_show_the_filter(scenario) -> None:
    quiet = noise_free(scenario)
    runs = {n: simulate(quiet, make_controller(n), 0) for n in ("mu", "mu_cbf")}
    window = {n: window_commands(r, quiet) for n, r in runs.items()}
    for name, result in runs.items():
        assert window[name]["tv_u_window"] == pytest.approx(result.metrics["tv_u_window"])
        assert 0 < window[name]["du_max_window"] <= window[name]["tv_u_window"]
    # Without noise, mu alone follows the arc smoothly; the filter's correction is the change.
    assert window["mu_cbf"]["tv_u_window"] > 2 * window["mu"]["tv_u_window"]


def test_matched_knobs_are_used_and_recorded(scenario) -> None:
    matched = {"rows": [{"controller": "ideal", "margin_m": 0.0165},
                        {"controller": "mu_cbf", "margin_m": 0.02},
                        {"controller": "mpc", "margin_m": None}]}
    assert matched_margins(matched) == {"mu_cbf": 0.02} and matched_margins(None) == {}
    out = smoothness(shortened("paper", 2.0), ["mu_cbf"], {"mu_cbf": 0.02}, seed=1)
    row = out["rows"]["mu_cbf"]
    assert out["seed"] == 1 and row["margin_m"] == 0.02 and row["min_h_m"] > 0.0
