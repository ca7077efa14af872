"""Measurement groups: the DSA-mu safety signal against a plain numpy formula."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.measurements import MEASUREMENTS, register_measurement, safety_signal
from testbed.arm.kinematics import Barrier, forward_kinematics, position_jacobian
from testbed.errors import ControllerError


def test_safety_signal_is_the_pseudo_inverse_of_the_normal() -> None:
    barrier = Barrier((1.0763, 0.2263))
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        q = np.array([-0.8, 1.8, -1.0]) + rng.normal(scale=0.4, size=3)
        s1, s2, s3, h = safety_signal(q, barrier.centre, barrier.ring_radius, 0.1)
        assert h == pytest.approx(float(barrier.h(q)), abs=1e-12)
        phi = max(0.0, 0.1 - h)
        jac = position_jacobian(q)
        diff = forward_kinematics(q) - np.array(barrier.centre)
        expected = phi * np.linalg.pinv(jac) @ (diff / np.linalg.norm(diff))
        np.testing.assert_allclose([s1, s2, s3], expected, atol=1e-12)
        if phi > 0:
            checked += 1
            # It moves the end-effector outward along the normal by exactly phi.
            np.testing.assert_allclose(jac @ np.array([s1, s2, s3]),
                                       phi * diff / np.linalg.norm(diff), atol=1e-12)
    assert checked > 10


def test_safety_signal_is_zero_outside_the_activation_zone() -> None:
    barrier = Barrier((5.0, 5.0))
    assert safety_signal(np.zeros(3), barrier.centre, barrier.ring_radius, 0.05)[:3] == (0, 0, 0)


def test_register_refuses_duplicates_and_bad_linear_groups() -> None:
    with pytest.raises(ControllerError, match="already exists"):
        register_measurement("tracking_error", MEASUREMENTS["tracking_error"])
    with pytest.raises(ControllerError, match="state_gain"):
        register_measurement("bad", type(MEASUREMENTS["tracking_error"])(3, "rad", np.ones(3)))


def test_batched_safety_signal_equals_the_scalar_one() -> None:
    from controllers.measurements import safety_signals

    rng = np.random.default_rng(5)
    q = np.array([-0.8, 1.8, -1.0]) + rng.normal(scale=0.4, size=(50, 3))
    centres = np.array([1.0763, 0.2263]) + rng.normal(scale=0.005, size=(50, 2))
    batched = safety_signals(q, centres, 0.2, 0.08)
    for i in range(50):
        scalar = safety_signal(q[i], tuple(centres[i]), 0.2, 0.08)[:3]
        np.testing.assert_allclose(batched[i], scalar, rtol=0, atol=1e-15)
    assert np.any(batched != 0) and np.any(np.all(batched == 0, axis=1))
