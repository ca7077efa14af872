"""The simulated plant of one scenario realization, and the scene compiled per scenario.

The scene is ``assets/arm3/scene.xml``; :func:`compile_scene` moves the obstacle and the
reference markers to the scenario's values on a ``mujoco.MjSpec`` (no XML string editing).
:func:`make_plant` returns the *simulated* model for one realization (perturbed masses and
inertias, actuator level, torque limits). Controllers never see it: they get
:class:`testbed.arm.model.NominalArm`.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import TypeVar

import mujoco
import mujoco.batch
import numpy as np

from testbed.arm.model import (
    ARM_PLANE_Z,
    ARM_XML,
    JOINTS,
    LINKS,
    MOTORS,
    SCENE_XML,
    SERVOS,
    check_timing,
    set_command_level,
)
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ModelError
from testbed.scenarios import Realization, Scenario

#: Number of reference markers in scene.xml.
N_REFERENCE_MARKERS = 36


def reference_marker_positions(scenario: Scenario) -> Array:
    """Marker positions on the scenario's circle, shape (36, 3) [m]."""
    angles = 2 * np.pi * np.arange(N_REFERENCE_MARKERS) / N_REFERENCE_MARKERS
    c, r = scenario.path.centre, scenario.path.radius
    return np.stack(
        [c[0] + r * np.cos(angles), c[1] + r * np.sin(angles), np.full_like(angles, ARM_PLANE_Z)],
        axis=-1,
    )


@functools.lru_cache(maxsize=32)
def compile_scene(scenario: Scenario) -> mujoco.MjModel:
    """Compile scene.xml with the obstacle, reference markers and timestep of ``scenario``.

    The scene is edited as a ``mujoco.MjSpec`` (bodies, geoms and sites found by name) and
    compiled once; elements keep scene.xml's order as MuJoCo reads it (the included arm
    first), so ids equal ``MjModel.from_xml_path(SCENE_XML)``'s; address them by name. The
    result is cached per scenario, so callers that modify it must copy it first
    (:func:`make_plant` does).

    Raises
    ------
    ModelError
        scene.xml lacks the obstacle body, one of its geoms or a reference marker site.

    """
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    cx, cy = scenario.obstacle_centre
    _named(spec.body("obstacle"), "body", "obstacle").pos = [cx, cy, ARM_PLANE_Z]
    radius = scenario.obstacle.radius
    # Cylinders: size = (radius, half height) [m]; the unused third entry stays as parsed.
    _named(spec.geom("obstacle_visual"), "geom", "obstacle_visual").size[:2] = [radius, 0.1]
    _named(spec.geom("safety_ring"), "geom", "safety_ring").size[:2] = [
        radius + scenario.obstacle.safety_distance, 0.001]
    for i, pos in enumerate(reference_marker_positions(scenario)):
        _named(spec.site(f"ref_{i:02d}"), "reference marker site", f"ref_{i:02d}").pos = pos
    spec.option.timestep = scenario.physics.timestep_s
    model = spec.compile()
    check_timing(model)
    return model


_Element = TypeVar("_Element")


def _named(element: _Element | None, kind: str, name: str) -> _Element:
    """``element`` (a spec's lookup by ``name``), or ModelError when scene.xml has none."""
    if element is None:
        raise ModelError(f"{SCENE_XML} has no {kind} named {name!r}")
    return element


def scale_links(model: mujoco.MjModel, mass_scale: Sequence[float] | Array,
                inertia_scale: Sequence[float] | Array) -> None:
    """Scale the masses and diagonal rotational inertias of links 1..3 of ``model`` in place."""
    for i, link in enumerate(LINKS):
        body = model.body(link)
        body.mass[:] = body.mass * mass_scale[i]
        body.inertia[:] = body.inertia * inertia_scale[i]


def make_plant(
    scenario: Scenario, realization: Realization, level: CommandLevel
) -> mujoco.MjModel:
    """The simulated plant for one realization: a private copy of the scene model.

    Link masses and the diagonal rotational inertias of links 1..3 are scaled by the
    realization's factors; torque limits, saturation and the servo gains (``kv_scale``) follow
    ``scenario.actuation``. At ``actuation.level = "torque"`` only the motor actuators exist:
    a velocity-level controller is refused (ModelError).
    """
    model = copy.deepcopy(compile_scene(scenario))
    scale_links(model, realization.mass_scale, realization.inertia_scale)
    set_command_level(model, _checked_level(scenario, level))
    set_servo_gains(model, scenario.actuation.kv_scale)
    limits = np.asarray(scenario.actuation.torque_limits)
    for names in (SERVOS, MOTORS):
        for i, name in enumerate(names):
            act = model.actuator(name)
            act.forcerange[:] = (-limits[i], limits[i])
            act.forcelimited[:] = int(scenario.actuation.saturate)
    for i, name in enumerate(MOTORS):
        act = model.actuator(name)
        act.ctrlrange[:] = (-limits[i], limits[i])
        act.ctrllimited[:] = int(scenario.actuation.saturate)
    return model


def _checked_level(scenario: Scenario, level: CommandLevel) -> CommandLevel:
    """``level``, unless the scenario is at the torque level and ``level`` is not."""
    if scenario.actuation.level == "torque" and level != "torque":
        raise ModelError(
            f"scenario {scenario.name!r} is at the torque level (actuation.level = 'torque'): "
            f"the motor actuators carry every command, got a {level!r}-level controller")
    return level


def set_servo_gains(model: mujoco.MjModel, kv_scale: float) -> None:
    """Scale the velocity servos' gains: tau = kv_scale kv (u - qdot) (gainprm[0], biasprm[2]).

    ``model`` must hold the XML's gains (a fresh copy): the scale multiplies what is there.
    """
    if kv_scale == 1.0:
        return
    for name in SERVOS:
        act = model.actuator(name)
        act.gainprm[0] = act.gainprm[0] * kv_scale
        act.biasprm[2] = act.biasprm[2] * kv_scale


@functools.lru_cache(maxsize=8)
def _nominal_arm(kv_scale: float) -> mujoco.MjModel:
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    set_servo_gains(model, kv_scale)
    return model


def nominal_arm_model(scenario: Scenario) -> mujoco.MjModel:
    """The unperturbed arm as the controllers know it: nominal links, the regime's servo gains.

    The servo stiffness is the designer's choice, not an uncertainty, so the nominal model a
    controller gets (:class:`testbed.arm.model.NominalArm`) carries the scenario's ``kv_scale``.
    Cached: callers copy it (``NominalArm`` does).
    """
    return _nominal_arm(float(scenario.actuation.kv_scale))


def _check_joints(model: mujoco.MjModel) -> None:
    """The loop reads [q; qdot] as qpos[0:3], qvel[0:3]: the arm's joints must be all dofs."""
    if [model.joint(j).qposadr[0] for j in JOINTS] != [0, 1, 2] or (model.nq, model.nv) != (3, 3):
        raise ModelError("the arm's joints must be the model's only dofs")


def batch_plant(scenario: Scenario, realizations: Sequence[Realization], level: CommandLevel,
                nthread: int = 0) -> tuple[mujoco.MjModel, mujoco.batch.Batch]:
    """The plants of N realizations as one ``mujoco.batch.Batch``, and the base model.

    ``make_plant`` scales the links' masses and inertias of the scene; the same products are
    formed here without a model copy per run (``Batch.expand``), and checked against
    ``make_plant`` on the first runs (any other per-run change there falls back to
    ``make_plant`` for every run).

    Parameters
    ----------
    scenario : Scenario
        The experiment.
    realizations : sequence of Realization
        One per run.
    level : {"velocity", "torque"}
        The command level (which actuators are on).
    nthread : int
        Physics threads of the batch (0: every CPU).

    Returns
    -------
    base : mujoco.MjModel
        ``make_plant`` of the first realization (names, actuators, timestep).
    batch : mujoco.batch.Batch
        N simulations with each run's masses and inertias.

    """
    scene = compile_scene(scenario)
    ids = [scene.body(link).id for link in LINKS]

    def scaled(r: Realization) -> tuple[Array, Array]:
        mass, inertia = scene.body_mass.copy(), scene.body_inertia.copy()
        for i, b in enumerate(ids):
            mass[b] = scene.body_mass[b] * r.mass_scale[i]
            inertia[b] = scene.body_inertia[b] * r.inertia_scale[i]
        return mass, inertia

    checked = [make_plant(scenario, r, level) for r in realizations[:2]]
    fields = [scaled(r) for r in realizations]
    same = all(np.array_equal(p.body_mass, f[0]) and np.array_equal(p.body_inertia, f[1])
               for p, f in zip(checked, fields, strict=False))
    if not same:
        plants = [make_plant(scenario, r, level) for r in realizations]
        fields = [(p.body_mass.copy(), p.body_inertia.copy()) for p in plants]
    base = checked[0]
    _check_joints(base)
    batch = mujoco.batch.Batch(base, len(fields), nthread=nthread)
    mass, inertia = batch.expand("body_mass"), batch.expand("body_inertia")
    for i, (m, j) in enumerate(fields):
        mass[i], inertia[i] = m, j
    # make_plant leaves derived constants (subtree masses, invweight0) nominal unless it runs
    # mj_setConst; the batch follows whichever it does.
    if any(not np.array_equal(p.body_subtreemass, scene.body_subtreemass) for p in checked):
        batch.set_const()
    return base, batch


class SinglePlant:
    """One realization's plant on a plain ``MjData``, behind the lockstep loop's batch interface.

    It has the part of ``mujoco.batch.Batch``'s interface the loop uses, so for N = 1 the loop
    runs the same code on either.

    A batch of one costs about twice the physics of a bare ``MjData`` per control step (the
    rollout call and its checks); a single run steps ``mj_step`` directly, with the same
    numbers bit for bit (tests/runner/test_batch.py).
    """

    nsim = 1

    def __init__(self, model: mujoco.MjModel) -> None:
        _check_joints(model)
        self.model, self.data = model, mujoco.MjData(model)

    def bind(self, name: str) -> Array:
        """A live (1, k) view of the MjData field ``name``."""
        return np.asarray(getattr(self.data, name))[None]

    @property
    def warning_counts(self) -> Array:
        """A live (1, mjNWARNING) view of MuJoCo's warning counters."""
        return self.data.warning.number[None]

    def reset(self) -> None:
        """Reset the data to the model's initial state."""
        mujoco.mj_resetData(self.model, self.data)

    def forward(self) -> None:
        """Recompute the derived quantities of the current state."""
        mujoco.mj_forward(self.model, self.data)

    def rollout(self, nstep: int, record: tuple[str, ...], ids: object,
                out: dict[str, Array]) -> dict[str, Array]:
        """``nstep`` physics steps; ``qfrc_actuator`` after the first (all the loop logs)."""
        model, data, step = self.model, self.data, mujoco.mj_step
        step(model, data)
        out["qfrc_actuator"][0, 0] = data.qfrc_actuator
        for _ in range(nstep - 1):
            step(model, data)
        return out
