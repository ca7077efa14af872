"""The torque level (issue 12, slice 5): what the physics says, measured.

The torque-level mu / DSA-mu designs are not built (docs/regimes.md says why): these tests pin
the measurements the note rests on.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from conftest import paper_corner
from controllers.registry import make_controller
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.safety.hocbf import HOCBFComputedTorque
from testbed.arm.model import ARM_XML, LINKS, NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.design.torque.synthesis import linearize_inverse_dynamics
from testbed.runner import simulate
from testbed.runner.context import make_contexts
from testbed.scenarios import SCENARIOS, Uncertainty, resolve_scenario

ONE = np.ones(3)


def test_the_nominal_inverse_dynamics_leave_a_double_integrator() -> None:
    """tau = M0 (qddot_d + a) + c0 on the nominal arm: a -> q is I/s^2 (2 % above 30 rad/s)."""
    lin = linearize_inverse_dynamics(SCENARIOS.get("paper_torque"), 2.5, mass_scale=ONE,
                                     inertia_scale=ONE)
    omega = np.array([30.0, 100.0, 300.0])
    gain = freqresp_batch(lin, omega) * -(omega**2)[:, None, None]
    np.testing.assert_allclose(gain.real, np.broadcast_to(np.eye(3), gain.shape), atol=0.02)


def _arm(scale: tuple[float, float, float]) -> NominalArm:
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    for i, link in enumerate(LINKS):
        model.body(link).mass[:] *= scale[i]
        model.body(link).inertia[:] *= scale[i]
    return NominalArm(model)


def test_an_unstructured_cover_of_the_torque_plant_exceeds_one() -> None:
    """sigma_max(M_i^-1 M0 - I) > 1 at a +-20 % corner: M(q) is ill-conditioned (cond ~ 113).

    This is the relative error of a -> q at high frequency, so no input-multiplicative full
    block can be robustly stabilized there (|W_I| > 1): why the torque mu is not built.
    """
    traj = sample_trajectory(SCENARIOS.get("paper_torque").path, 1e-3, 7.0)
    q = traj.q[1500]
    corner = (1.2, 1.2, 0.8)
    m0, mi = NominalArm().mass_matrix(q), _arm(corner).mass_matrix(q)
    closed_form = np.linalg.norm(np.linalg.solve(mi, m0) - np.eye(3), 2)
    assert closed_form > 1.5 and np.linalg.cond(m0) > 100
    g0, gi = (freqresp_batch(linearize_inverse_dynamics(
        SCENARIOS.get("paper_torque"), 1.5, mass_scale=np.array(c), inertia_scale=np.array(c)),
        np.array([300.0]))[0] for c in (ONE, corner))
    rel = np.linalg.norm(np.linalg.solve(g0, gi) - np.eye(3), 2)
    assert abs(rel - closed_form) < 0.01 * closed_form  # both 1.542 at t = 1.5 s
    # (where a joint's velocity crosses zero, e.g. t = 6.5 s, MuJoCo's Coulomb friction
    # constraint enters the linearization and the two part: 0.87 against 1.58)


def _ctc_change(scenario) -> float:  # type: ignore[no-untyped-def]
    rmse = [simulate(dataclasses.replace(scenario, uncertainty=u), make_controller("ctc"),
                     0).metrics["rmse_m"]
            for u in (Uncertainty(mode="none"),
                      Uncertainty(mode="fixed", mass_scale=(1.2,) * 3, inertia_scale=(1.2,) * 3))]
    return 100 * (rmse[1] - rmse[0]) / rmse[0]


def test_the_uncertainty_matters_only_without_the_disturbance() -> None:
    """paper_torque_free, +20 % corner, CTC (the torque-level design that exists).

    With the Sec. V disturbance the RMSE (7.56 mm) is the disturbance's and the corner moves it
    by 0.46 %: the inertial torque error (0.2 x 0.87 N m peak) is ~30x below 5 N m. Without it
    the corner moves the RMSE (0.146 mm) by 11.7 %: the masses act, on a far smaller error.
    """
    free = SCENARIOS.get("paper_torque_free")
    assert abs(_ctc_change(free)) < 5.0
    quiet = resolve_scenario("paper_torque_free", sets=["disturbance.enabled=false"])
    assert _ctc_change(quiet) > 5.0


def test_the_hocbf_filter_is_the_projection_onto_its_half_space() -> None:
    scenario = SCENARIOS.get("paper_torque")
    traj = sample_trajectory(scenario.path, 1e-3, 3.0)
    from testbed.runner.plant import make_plant

    ctrl = HOCBFComputedTorque()
    context = make_contexts(scenario, [scenario.realize(0)], traj,
                            make_plant(scenario, scenario.realize(0), "torque"))[0]
    ctrl.reset(context)
    k = int(np.argmin(context.barrier.h(traj.q)))  # deepest into the ring: the bound binds
    q, qdot = traj.q[k], traj.qdot[k]
    g = context.barrier.gradient(q)
    a = ctrl.safe_acceleration(np.zeros(3), q, qdot)
    assert ctrl.active_steps == 1 and np.allclose(np.cross(a, g), 0, atol=1e-9)  # a along g
    again = ctrl.safe_acceleration(a, q, qdot)  # on the boundary: unchanged
    np.testing.assert_allclose(again, a, atol=1e-9)
    far = ctrl.safe_acceleration(a + 5 * g, q, qdot)  # inside: unchanged
    np.testing.assert_allclose(far, a + 5 * g)


def test_the_torque_cascade_is_safe_at_the_four_mass_corners() -> None:
    """ctc_hocbf on paper_torque (seed 0, 3 s: the obstacle arc): min h >= 0 at every corner.

    Measured over 7 s: min h +8.5 to +10.7 mm, RMSE 21.2-21.4 mm (CTC alone: -30.1 mm).
    """
    for corner in [(0.8, 0.8, 0.8), (1.2, 1.2, 1.2), (0.8, 1.2, 0.8), (1.2, 0.8, 1.2)]:
        scenario = dataclasses.replace(paper_corner(corner, duration_s=3.0),
                                       actuation=SCENARIOS.get("paper_torque").actuation)
        metrics = simulate(scenario, make_controller("ctc_hocbf"), 0).metrics
        assert not metrics["diverged"] and metrics["min_h_m"] > 0.0, (corner, metrics["min_h_m"])


def test_mass_normalized_coordinates_shrink_the_torque_cover() -> None:
    """With T = Mbar^-1/2 the corners' error T^-1 M_i^-1 M0 T - I is at most 0.3 (joint: 1.58)."""
    from testbed.design.torque.synthesis import input_transform
    from testbed.design.uncertainty import FAMILY_TIMES

    scenario = SCENARIOS.get("paper_torque")
    transform = input_transform(scenario)
    traj = sample_trajectory(scenario.path, 1e-3, 7.0)
    worst_joint = worst_normalized = 0.0
    for corner in [(a, b, c) for a in (0.8, 1.2) for b in (0.8, 1.2) for c in (0.8, 1.2)]:
        arm = _arm(corner)
        for t in FAMILY_TIMES:
            q = traj.q[int(round(t * 1000))]
            e = np.linalg.solve(arm.mass_matrix(q), NominalArm().mass_matrix(q))
            worst_joint = max(worst_joint, np.linalg.norm(e - np.eye(3), 2))
            normalized = np.linalg.solve(transform, e @ transform) - np.eye(3)
            worst_normalized = max(worst_normalized, np.linalg.norm(normalized, 2))
    assert worst_joint > 1.5 and worst_normalized < 0.3, (worst_joint, worst_normalized)


def test_an_acceleration_design_runs_through_the_inverse_dynamics(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from controllers.lti.inverse_dynamics import TRANSFORM_KEY, InverseDynamics, lti_controller
    from controllers.lti.spec import LTISpec

    gain = 100.0 * np.eye(3)  # u = K e, a = qddot_d + u: a 10 rad/s spring, run for 1 s
    meta = {"plant_hash": None, "regime": "paper_torque",
            "synthesis": {TRANSFORM_KEY: np.eye(3).tolist()}}
    spec = LTISpec(A=np.zeros((0, 0)), B=np.zeros((0, 3)), C=np.zeros((3, 0)), D=gain, dt=1e-3,
                   name="k", command_level="torque", inputs=("tracking_error",), metadata=meta)
    controller = lti_controller(spec)
    assert isinstance(controller, InverseDynamics) and controller.command_level == "torque"
    npz, _ = spec.save(tmp_path / "k")
    assert isinstance(make_controller(str(npz)), InverseDynamics)
    scenario = resolve_scenario("paper_torque_free", sets=["duration=1"])
    assert not simulate(scenario, controller, 0).diverged
