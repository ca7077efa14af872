"""Corollary 1's L_inf bound: the L1 norm against closed forms, the stored loop, one run."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from conftest import shortened
from testbed.errors import TestbedError
from testbed.study.theorems.impulse import impulse_l1, peak_to_peak
from testbed.study.theorems.tracking_bound import error_loop, tracking_bound


def test_first_order_l1_is_k_over_a() -> None:
    assert impulse_l1(ct.ss(ct.tf([3.0], [1.0, 2.0])))[0, 0] == pytest.approx(1.5, rel=1e-4)
    # a direct term counts as an impulse of weight |D|: (s + 3) / (s + 1) = 1 + 2 / (s + 1)
    assert impulse_l1(ct.ss(ct.tf([1.0, 3.0], [1.0, 1.0])))[0, 0] == pytest.approx(3.0, rel=1e-4)


@pytest.mark.parametrize("zeta", [0.1, 0.5])
def test_underdamped_second_order_exceeds_its_hinf_peak(zeta: float) -> None:
    w = 7.0
    sys = ct.ss(ct.tf([w * w], [1.0, 2 * zeta * w, w * w]))
    l1 = impulse_l1(sys)[0, 0]
    exact = 1.0 / math.tanh(math.pi * zeta / (2.0 * math.sqrt(1.0 - zeta**2)))
    assert l1 == pytest.approx(exact, rel=1e-4)
    hinf = 1.0 / (2 * zeta * math.sqrt(1 - zeta**2)) if zeta < 1 / math.sqrt(2) else 1.0
    peak = np.abs(sys(1j * np.logspace(-1, 2, 2000))).max()
    assert peak == pytest.approx(hinf, rel=1e-3)
    assert l1 > hinf


def test_mimo_rows_sum_and_refusals() -> None:
    sys = ct.ss(np.diag([-1.0, -4.0]), np.eye(2), np.array([[1.0, 1.0], [0.0, 2.0]]),
                np.zeros((2, 2)))
    assert np.allclose(impulse_l1(sys), [[1.0, 0.25], [0.0, 0.5]], rtol=1e-4)
    assert peak_to_peak(sys) == pytest.approx(1.25, rel=1e-4)
    with pytest.raises(TestbedError, match="not stable"):
        impulse_l1(ct.ss(ct.tf([1.0], [1.0, -1.0])))
    with pytest.raises(TestbedError, match="continuous"):
        impulse_l1(ct.ss(ct.tf([1.0], [1.0, -0.5], 0.01)))


@pytest.mark.shipped("dsa_mu.plant.npz", "dsa_mu.json", "mu.plant.npz", "mu.json")
def test_error_loop_is_the_certified_closed_loop() -> None:
    from controllers.registry import SYNTHESIZED_DIR
    from testbed.design.plants import TrackingWeights
    from testbed.design.stored import load_analysis

    # z_p = W_p e: the stored N's (z_p <- wd) block is W_p times our e map (theta at theta_0)
    for name, zp in (("mu", slice(3, 6)), ("dsa_mu", slice(5, 8))):
        loop = error_loop(name, activation=None)
        n = load_analysis(SYNTHESIZED_DIR, name)["N"]
        w_p = TrackingWeights(low_frequency=0.01).performance()
        for w in (0.3, 3.0, 30.0):
            ours = complex(w_p(1j * w)) * loop(1j * w)
            assert np.allclose(ours, n(1j * w)[zp, :3], rtol=1e-6, atol=1e-9)
    off, on = error_loop("dsa_mu", activation=0.0), error_loop("dsa_mu", activation=1.0)
    assert np.abs(off(3j) - on(3j)).max() > 1e-4  # the activation is really closed
    with pytest.raises(TestbedError, match="no Delta_p block"):
        error_loop("hinf")


@pytest.mark.shipped("dsa_mu.plant.npz", "dsa_mu.json", "dsa_mu.npz")
def test_bound_covers_the_measured_response() -> None:
    from testbed.study.theorems.runs import disturbance_response

    scenario = shortened("paper", 4.0)  # the disturbance's first second (3-4 s)
    bound = tracking_bound("dsa_mu", scenario)
    assert bound.disturbance_peaks == pytest.approx([5 / 1000, 4 / 500, 3 / 150])
    measured = disturbance_response(scenario, "dsa_mu")
    assert measured["scenario"].endswith("/quiet")
    for x, b in zip(measured["joint_rad"], bound.joint_bound_rad, strict=True):
        assert 0 < x <= b
    assert 0 < measured["end_effector_m"] <= bound.end_effector_bound_m
