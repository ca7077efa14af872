"""Theorem 2's chattering measure on signals with known answers, and on two real runs."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from testbed.study.theorems.chattering import (
    CUTOFF_HZ,
    RATE_THRESHOLD,
    chattering,
    high_frequency_fraction,
    switches,
)

DT = 1e-3
T = np.arange(1500) * DT  # 1.5 s, about the obstacle window


def test_a_square_wave_chatters() -> None:
    u = 0.05 * np.sign(np.sin(2 * np.pi * 100.0 * T + 0.1))  # 100 Hz over 1.5 s
    edges = int(np.count_nonzero(np.diff(u)))
    assert edges == 299  # the 300th falls after the last sample
    m = chattering(u)
    assert m.switches == (edges,) and m.reversals == (edges - 1,)
    assert m.hf_fraction > 0.9 and not m.chattering_free


def test_a_one_step_zigzag_chatters() -> None:
    u = 0.2 + 0.01 * (-1.0) ** np.arange(T.size)  # every step: |du/dt| = 20 rad/s^2
    m = chattering(np.column_stack([u, np.zeros_like(u), u]))
    assert m.reversals == (T.size - 2, 0, T.size - 2) and not m.chattering_free


def test_a_smooth_sine_does_not() -> None:
    u = 0.5 * np.sin(2 * np.pi * 1.0 * T)  # 3.1 rad/s^2 at most, all below 50 Hz
    m = chattering(u)
    assert m.switches == (0,) and m.hf_fraction < 1e-6 and m.chattering_free


def test_a_step_has_one_change() -> None:
    u = np.where(T < 0.7, 0.0, 0.1)
    assert switches(u, RATE_THRESHOLD["velocity"]) == 1
    m = chattering(u)
    assert m.switches == (1,) and m.reversals == (0,) and m.chattering_free
    # below the threshold (a ramp of the same size over 50 ms) it is no change at all
    ramp = np.clip((T - 0.7) / 0.05, 0.0, 1.0) * 0.1
    assert switches(ramp, RATE_THRESHOLD["velocity"]) == 0


def test_high_frequency_fraction() -> None:
    lo, hi = np.sin(2 * np.pi * 5 * T), np.sin(2 * np.pi * 200 * T)
    assert high_frequency_fraction(lo) < 1e-4
    assert high_frequency_fraction(hi) > 0.99
    assert high_frequency_fraction(lo + hi) == pytest.approx(0.5, abs=0.02)
    assert high_frequency_fraction(np.full(100, 3.0)) == 0.0  # a flat line has no power
    assert high_frequency_fraction(np.linspace(0, 1, 100)) == 0.0  # nor a trend
    assert CUTOFF_HZ == 50.0


def test_torque_level_threshold() -> None:
    u = np.where(T < 0.7, 0.0, 0.5)  # a 0.5 N m step: 500 N m/s, below 1000
    assert chattering(u, "torque").switches == (0,)
    assert chattering(u, "torque").rate_unit == "N m/s"


@pytest.mark.shipped("dsa_mu.npz", "dsa_mu.json", "mu.npz", "mu.json")
def test_real_noise_free_runs() -> None:
    from testbed.study.theorems.runs import chattering_runs

    data = chattering_runs(shortened("paper", 3.0), ["dsa_mu", "mu_cbf"])
    assert data["scenario"].endswith("noise-free")
    for name in ("dsa_mu", "mu_cbf"):
        row = data["rows"][name]
        m = row["measure"]
        assert row["level"] == "velocity" and m["samples"] == 1527  # the whole window
        assert m["rate_threshold"] == 10.0 and m["rate_unit"] == "rad/s^2"
    dsa, cbf = data["rows"]["dsa_mu"]["measure"], data["rows"]["mu_cbf"]["measure"]
    # the LTI design's command never moves 10 mrad/s in one step; the cascade's does
    assert dsa["switches"] == [0, 0, 0] and dsa["chattering_free"]
    assert sum(cbf["switches"]) >= 3 and cbf["hf_fraction"] > dsa["hf_fraction"]
