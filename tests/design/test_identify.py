"""The identified outer-loop plant against MuJoCo's own linearization."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.identify import (
    collect_data,
    identify_outer_loop,
    linearize_outer_loop,
    plant_hash,
)

DT = 1e-3


@pytest.fixture(scope="module")
def identified():
    return identify_outer_loop(collect_data())


def _relative_error(a, b, omega):
    ga, gb = freqresp_batch(a, omega), freqresp_batch(b, omega)
    return np.linalg.norm(ga - gb, ord=2, axis=(1, 2)) / np.linalg.norm(gb, ord=2, axis=(1, 2))


def test_identified_matches_transition_fd_across_control_band(identified) -> None:
    """Stated error: <= 5 % on 0.1-100 rad/s, <= 8 % up to 300 rad/s (the servo band)."""
    linear = linearize_outer_loop(t=2.5)  # middle of the identification window
    band = np.logspace(-1, 2, 40)
    assert _relative_error(identified, linear, band).max() < 0.05
    servo = np.logspace(2, np.log10(300), 10)
    assert _relative_error(identified, linear, servo).max() < 0.08


def test_identified_structure(identified) -> None:
    eig = np.linalg.eigvals(identified.A)
    assert np.sum(np.isclose(eig, 1.0, atol=1e-12)) == 3  # exact integrators
    servo = np.sort(np.abs(eig[~np.isclose(eig, 1.0, atol=1e-12)]))
    assert np.all(servo < 0.9)  # servo modes well above 100 rad/s: |z| = exp(-w dt)
    # DC behaviour of the servo: q ~= integral of u, i.e. dt * (I - A)^-1 ... gain ~ I/(z - 1).
    w = 1e-2
    g = freqresp_batch(identified, np.array([w]))[0]
    np.testing.assert_allclose(g * (np.exp(1j * w * DT) - 1) / DT, np.eye(3), atol=0.03)


def test_transition_fd_matches_the_servo_model() -> None:
    """mjd_transitionFD composes the substeps: its DC gain is the servo's kv/(kv + d)."""
    linear = linearize_outer_loop(t=2.5)
    a = linear.A
    eig = np.sort(np.abs(np.linalg.eigvals(a)))
    assert np.allclose(eig[-3:], 1.0, atol=1e-9)
    # Velocity rows: steady-state qdot for a unit u is kv / (kv + damping) per joint, up to
    # the Coriolis coupling at this moving operating point (< 0.1 %).
    av, bv = a[3:, 3:], linear.B[3:]
    dc = np.linalg.solve(np.eye(3) - av, bv)
    kv, damping = np.array([1000.0, 500.0, 150.0]), 0.05
    np.testing.assert_allclose(np.diag(dc), kv / (kv + damping), rtol=1e-3)


def test_plant_hash_is_the_stored_designs_and_tells_realizations_apart(identified) -> None:
    """The hash every default design's sidecar records is that of today's identification.

    A copy of the realization hashes the same; one ulp in one entry of A, another dt, or
    another model (MuJoCo's linearization) hashes differently.
    """
    from controllers.lti.spec import load_lti
    from controllers.registry import SYNTHESIZED_DIR
    from testbed.design.velocity.designs import DESIGNS

    digest = plant_hash(identified)
    for name in DESIGNS:
        assert load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["plant_hash"] == digest, name
    parts = [np.array(getattr(identified, k), copy=True) for k in "ABCD"]
    assert plant_hash(ct.ss(*parts, identified.dt)) == digest
    bumped = parts[0].copy()
    bumped[0, 0] = np.nextafter(bumped[0, 0], np.inf)
    assert plant_hash(ct.ss(bumped, *parts[1:], identified.dt)) != digest
    assert plant_hash(ct.ss(*parts, 2 * identified.dt)) != digest
    assert plant_hash(linearize_outer_loop(t=2.5)) != digest


def test_stored_mpc_model_is_the_identification_of_the_nominal_arm(identified) -> None:
    """MPC reads its model from the synthesis output; it must be today's identification."""
    from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model
    from controllers.registry import SYNTHESIZED_DIR

    stored = load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE)
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(stored, name), getattr(identified, name))
    assert stored.dt == identified.dt == DT
