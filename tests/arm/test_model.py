"""The MJCF model: Table I, naming, clean stepping, FK against MuJoCo, the servo inner loop."""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from testbed.arm.kinematics import LINK_LENGTHS, forward_kinematics, position_jacobian
from testbed.arm.model import (
    ARM_PLANE_Z,
    JOINTS,
    LINKS,
    MOTORS,
    SCENE_XML,
    SERVOS,
    NominalArm,
    actuator_ids,
    set_command_level,
)
from testbed.runner.plant import compile_scene, make_plant, reference_marker_positions
from testbed.scenarios import SCENARIOS

TABLE_I_MASS = 2.0


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return compile_scene(SCENARIOS.get("nominal"))


def test_table_one_parameters_read_back(scene: mujoco.MjModel) -> None:
    for i, link in enumerate(LINKS):
        body = scene.body(link)
        assert body.mass[0] == pytest.approx(TABLE_I_MASS)
        length = LINK_LENGTHS[i]
        # Centre of mass mid-link, inertia of a solid rod of radius 0.025 m about its centre.
        np.testing.assert_allclose(body.ipos, [length / 2, 0, 0], atol=1e-12)
        r = 0.025
        expected = [TABLE_I_MASS * r**2 / 2] + [TABLE_I_MASS * (3 * r**2 + length**2) / 12] * 2
        np.testing.assert_allclose(np.sort(body.inertia), np.sort(expected), rtol=1e-5)
    # Link lengths: child body offsets and the end-effector site.
    assert scene.body("link2").pos[0] == pytest.approx(LINK_LENGTHS[0])
    assert scene.body("link3").pos[0] == pytest.approx(LINK_LENGTHS[1])
    assert scene.site("ee").pos[0] == pytest.approx(LINK_LENGTHS[2])
    # Control period 1 ms is a whole number of physics steps; implicitfast integrator.
    assert (1e-3 / scene.opt.timestep) == pytest.approx(round(1e-3 / scene.opt.timestep))
    assert scene.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Joint friction F(qdot): viscous damping plus Coulomb frictionloss.
    for joint in JOINTS:
        assert scene.joint(joint).damping[0] > 0
        assert scene.joint(joint).frictionloss[0] > 0


#: Model arrays the scene edit may change: the obstacle's place and size, the markers, and what
#: MuJoCo derives from them (bounding volumes; the static obstacle body's inertia from its
#: resized geoms, the world's subtree mass and centre, cameras and lights tracking that centre).
_EDITED = {"body_pos", "geom_size", "geom_rbound", "geom_aabb", "site_pos", "bvh_aabb",
           "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass",
           "cam_poscom0", "light_poscom0"}
#: Bodies whose rows of the per-body arrays may change.
_EDITED_BODIES = {"world", "obstacle", "reference_path"}


def test_the_scene_edit_sets_the_scenario_and_changes_nothing_else() -> None:
    """MjSpec edits by name: obstacle, safety ring and markers move; the rest is scene.xml."""
    base = SCENARIOS.get("paper")
    scenario = dataclasses.replace(base, obstacle=dataclasses.replace(
        base.obstacle, radius=0.12, safety_distance=0.04, position=(0.9, 0.35)))
    edited, plain = compile_scene(scenario), mujoco.MjModel.from_xml_path(str(SCENE_XML))
    changed = set()
    for field in dir(plain):
        value = getattr(plain, field)
        if isinstance(value, np.ndarray) and not np.array_equal(value, getattr(edited, field)):
            changed.add(field)
    assert changed <= _EDITED, sorted(changed - _EDITED)
    for field in sorted(changed & {f for f in _EDITED if f.startswith("body_")}):
        rows = np.flatnonzero(np.any(getattr(plain, field).reshape(plain.nbody, -1)
                                     != getattr(edited, field).reshape(plain.nbody, -1), axis=1))
        assert {plain.body(int(i)).name for i in rows} <= _EDITED_BODIES, field
    np.testing.assert_array_equal(edited.body("obstacle").pos, [0.9, 0.35, ARM_PLANE_Z])
    np.testing.assert_array_equal(edited.geom("obstacle_visual").size, [0.12, 0.1, 0.0])
    np.testing.assert_array_equal(edited.geom("safety_ring").size, [0.12 + 0.04, 0.001, 0.0])
    markers = [edited.site(f"ref_{i:02d}").pos for i in range(36)]
    np.testing.assert_array_equal(markers, reference_marker_positions(scenario))
    for name in ("ee", "obstacle_centre"):
        np.testing.assert_array_equal(edited.site(name).pos, plain.site(name).pos)


def test_every_component_is_named(scene: mujoco.MjModel) -> None:
    kinds = {
        "body": (scene.nbody, scene.body), "joint": (scene.njnt, scene.joint),
        "geom": (scene.ngeom, scene.geom), "site": (scene.nsite, scene.site),
        "actuator": (scene.nu, scene.actuator), "camera": (scene.ncam, scene.camera),
        "light": (scene.nlight, scene.light),
    }
    for kind, (count, getter) in kinds.items():
        start = 1 if kind == "body" else 0  # the world body is implicit
        unnamed = [i for i in range(start, count) if not getter(i).name]
        assert not unnamed, f"unnamed {kind}(s): {unnamed}"
    assert [scene.actuator(n).name for n in SERVOS] == list(JOINTS)


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_scene_steps_two_seconds_without_warnings(scene: mujoco.MjModel, level: str) -> None:
    model = copy.deepcopy(scene)
    set_command_level(model, level)  # type: ignore[arg-type]
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    acts = actuator_ids(model, level)  # type: ignore[arg-type]
    for k in range(int(2.0 / model.opt.timestep)):
        if k % 20 == 0:
            lo, hi = model.actuator_ctrlrange[acts].T
            data.ctrl[acts] = rng.uniform(lo, hi) * 0.3
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos))


def test_forward_kinematics_matches_mujoco_site(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, size=3)
        data.qpos[:] = q
        mujoco.mj_kinematics(scene, data)
        site = data.site("ee").xpos
        np.testing.assert_allclose(forward_kinematics(q), site[:2], atol=1e-12)
        assert site[2] == pytest.approx(ARM_PLANE_Z)


def test_position_jacobian_matches_mujoco_and_finite_differences(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    rng = np.random.default_rng(2)
    jacp = np.zeros((3, scene.nv))
    for _ in range(10):
        q = rng.uniform(-2.5, 2.5, size=3)
        data.qpos[:] = q
        mujoco.mj_kinematics(scene, data)
        mujoco.mj_comPos(scene, data)
        mujoco.mj_jacSite(scene, data, jacp, None, scene.site("ee").id)
        np.testing.assert_allclose(position_jacobian(q), jacp[:2], atol=1e-12)
        eps = 1e-6
        fd = np.stack(
            [(forward_kinematics(q + eps * e) - forward_kinematics(q - eps * e)) / (2 * eps)
             for e in np.eye(3)], axis=-1,
        )
        np.testing.assert_allclose(position_jacobian(q), fd, atol=1e-8)


def _servo_model(kind: str = "nominal") -> tuple[mujoco.MjModel, mujoco.MjData]:
    scenario = SCENARIOS.get(kind)
    model = make_plant(scenario, scenario.realize(0), "velocity")
    data = mujoco.MjData(model)
    return model, data


def test_servo_follows_velocity_step_with_documented_bandwidth() -> None:
    """A small step in the velocity command: the response matches the linear servo model
    qdot' = -M^-1 (Kv + D) qdot + M^-1 Kv u, whose slowest pole is the documented bandwidth."""
    model, data = _servo_model()
    q0 = np.array([-0.8, 1.8, -1.0])
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    mass = np.zeros((3, 3))
    mujoco.mj_fullM(model, data, mass)
    kv = np.array([model.actuator(n).gainprm[0] for n in SERVOS])
    damping = model.dof_damping.copy()
    a_servo = -np.linalg.solve(mass, np.diag(kv + damping))
    bandwidth = np.min(np.abs(np.linalg.eigvals(a_servo)))
    assert bandwidth >= 200.0, "the README promises a servo bandwidth of at least 200 rad/s"
    model.dof_frictionloss[:] = 0.0  # compare with the linear model, friction aside
    step = np.array([0.05, -0.05, 0.05])  # small enough not to saturate
    data.ctrl[:3] = step
    t_end = 0.02
    for _ in range(int(t_end / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert np.all(np.abs(data.actuator_force[:3]) < model.actuator_forcerange[:3, 1])
    predicted_final = np.linalg.solve(np.diag(kv + damping), kv * step)
    # 20 ms is > 4 time constants of the slowest pole: within 2 % of the static gain.
    np.testing.assert_allclose(data.qvel, predicted_final, rtol=0.02, atol=2e-4)


def test_servo_saturates_at_torque_limit() -> None:
    model, data = _servo_model()
    data.qpos[:] = [-0.8, 1.8, -1.0]
    data.ctrl[:3] = [3.0, -3.0, 3.0]
    limits = model.actuator_forcerange[:3, 1]
    mujoco.mj_step(model, data)
    np.testing.assert_allclose(np.abs(data.actuator_force[:3]), limits)
    assert np.all(np.abs(data.actuator_force[3:]) == 0), "motors must be disabled"


def test_torque_level_disables_servos() -> None:
    scenario = SCENARIOS.get("nominal")
    model = make_plant(scenario, scenario.realize(0), "torque")
    data = mujoco.MjData(model)
    data.ctrl[:] = [1.0, 1.0, 1.0, 2.0, -1.0, 0.5]
    mujoco.mj_step(model, data)
    ids = [model.actuator(n).id for n in MOTORS]
    np.testing.assert_allclose(data.actuator_force[ids], [2.0, -1.0, 0.5])
    np.testing.assert_allclose(data.actuator_force[[model.actuator(n).id for n in SERVOS]], 0.0)


def test_perturbation_changes_plant_but_not_nominal_model() -> None:
    scenario = SCENARIOS.get("uncertain")
    realization = scenario.realize(7)
    plant = make_plant(scenario, realization, "velocity")
    nominal = NominalArm()
    masses = np.array([plant.body(n).mass[0] for n in LINKS])
    np.testing.assert_allclose(masses, TABLE_I_MASS * realization.mass_scale)
    assert np.all(np.abs(realization.mass_scale - 1) <= 0.2)
    assert not np.allclose(masses, TABLE_I_MASS)
    np.testing.assert_allclose(nominal.masses(), TABLE_I_MASS)
    # The cached scene the nominal view is compiled from is untouched.
    np.testing.assert_allclose(
        [compile_scene(scenario).body(n).mass[0] for n in LINKS], TABLE_I_MASS
    )
