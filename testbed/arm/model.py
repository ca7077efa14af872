"""The arm's MuJoCo model: asset files, names, timing, actuator levels and the nominal model.

The MJCF files are package data (``testbed.arm.assets``, mapped from the top-level ``assets/``
folder) found with :mod:`importlib.resources`, so an installed testbed finds them too.
:class:`NominalArm` is what model-based controllers get: it is built from the unperturbed model
and never sees a realization. The simulated, perturbed plant of one scenario realization is
:func:`testbed.runner.plant.make_plant`. Importing this module sets no environment variable.
"""

from __future__ import annotations

import copy
import functools
import importlib.resources
from pathlib import Path

import mujoco
import numpy as np

from testbed.arm.types import Array, CommandLevel
from testbed.errors import ModelError

#: The arm's MJCF folder inside the installed package (``assets/arm3`` in the source tree).
ASSETS_DIR = Path(str(importlib.resources.files("testbed.arm.assets") / "arm3"))
ARM_XML = ASSETS_DIR / "arm3.xml"
SCENE_XML = ASSETS_DIR / "scene.xml"

JOINTS: tuple[str, str, str] = ("joint1", "joint2", "joint3")
LINKS: tuple[str, str, str] = ("link1", "link2", "link3")
SERVOS: tuple[str, str, str] = JOINTS
MOTORS: tuple[str, str, str] = ("joint1_torque", "joint2_torque", "joint3_torque")
#: Actuator group of each command level (``opt.disableactuator`` bit).
ACTUATOR_GROUP: dict[str, int] = {"velocity": 0, "torque": 1}
#: Control period of the outer loop, Table I [s].
CONTROL_PERIOD_S = 0.001
#: Height of the arm plane above the floor [m] (base body z).
ARM_PLANE_Z = 0.1


def check_timing(model: mujoco.MjModel) -> None:
    """Refuse a model whose physics timestep does not divide the control period."""
    ratio = CONTROL_PERIOD_S / model.opt.timestep
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ModelError(
            f"control period {CONTROL_PERIOD_S} s must be a whole multiple of the physics "
            f"timestep, got timestep {model.opt.timestep} s"
        )


def substeps(model: mujoco.MjModel) -> int:
    """Physics steps per control period."""
    return int(round(CONTROL_PERIOD_S / model.opt.timestep))


def set_command_level(model: mujoco.MjModel, level: CommandLevel) -> None:
    """Enable the servo (``velocity``) or the motor (``torque``) actuators, disable the other."""
    if level not in ACTUATOR_GROUP:
        raise ModelError(f"command level must be one of {sorted(ACTUATOR_GROUP)}, got {level!r}")
    other = 1 - ACTUATOR_GROUP[level]
    model.opt.disableactuator = 1 << other


def actuator_ids(model: mujoco.MjModel, level: CommandLevel) -> list[int]:
    """Actuator ids for one level, in joint order."""
    names = SERVOS if level == "velocity" else MOTORS
    return [model.actuator(n).id for n in names]


@functools.lru_cache(maxsize=1)
def _nominal_arm_model() -> mujoco.MjModel:
    """The unperturbed arm, compiled once per process (callers copy it)."""
    return mujoco.MjModel.from_xml_path(str(ARM_XML))


class NominalArm:
    """The nominal rigid-body model a model-based controller may use.

    Built from the unperturbed scene model; controllers never see the simulated plant's
    parameters. Methods are not thread-safe (they share one MjData).
    """

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = copy.deepcopy(model if model is not None else _nominal_arm_model())
        self._data = mujoco.MjData(self.model)
        self._mass = np.zeros((self.model.nv, self.model.nv))
        self.servo_gain = np.array([self.model.actuator(n).gainprm[0] for n in SERVOS])
        self.servo_gain.setflags(write=False)
        self.damping = np.array(self.model.dof_damping)
        self.damping.setflags(write=False)

    def _update(self, q: Array, qdot: Array) -> None:
        self._data.qpos[:] = q
        self._data.qvel[:] = qdot
        mujoco.mj_fwdPosition(self.model, self._data)
        mujoco.mj_fwdVelocity(self.model, self._data)

    def mass_matrix(self, q: Array) -> Array:
        """Nominal inertia matrix M0(q) [kg m^2], shape (3, 3)."""
        self._update(q, np.zeros(3))
        mujoco.mj_fullM(self.model, self._data, self._mass)
        return self._mass.copy()

    def dynamics(self, q: Array, qdot: Array) -> tuple[Array, Array]:
        """M0(q) and c0(q, qdot) = Coriolis/centrifugal + viscous friction torque [N m].

        Coulomb friction (``frictionloss``) is not in c0: it is a set-valued constraint force.
        """
        self._update(q, qdot)
        mujoco.mj_fullM(self.model, self._data, self._mass)
        return self._mass.copy(), self._data.qfrc_bias + self.damping * qdot

    def masses(self) -> Array:
        """Nominal link masses [kg]."""
        return np.array([self.model.body(n).mass[0] for n in LINKS])

    def inertias(self) -> Array:
        """Nominal link principal inertias [kg m^2], shape (3, 3)."""
        return np.array([self.model.body(n).inertia for n in LINKS])
