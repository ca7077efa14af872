"""The controller interface: what a controller sees each step and what it returns.

The runner owns time, noise and logging. A controller is reset once per run with a
:class:`ControllerContext` (nominal model, reference, believed obstacle, limits) and then called
once per control period with an :class:`Observation` of *measured* signals. It returns a
command at its declared level: joint-velocity commands to the torque servos [rad/s] or joint
torques [N m].
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import NamedTuple

from testbed.arm.kinematics import Barrier
from testbed.arm.model import NominalArm
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array, CommandLevel


class Observation(NamedTuple):
    """Measured signals at control instant k.

    The arrays belong to the runner's logs: read them, do not write to them.

    Attributes
    ----------
    k : int
        Control step index.
    t : float
        Time k * dt [s].
    q : array (3,)
        Measured joint angles, with sensor noise [rad].
    qdot : array (3,)
        Measured joint velocities, with sensor noise [rad/s].
    q_d, qdot_d, qddot_d : arrays (3,)
        Reference joint angle [rad], velocity [rad/s], acceleration [rad/s^2]; rows k of
        ``ControllerContext.reference``.
    state : array (6,)
        The measured state [q; qdot] as one vector (``q`` and ``qdot`` are views into it).

    """

    k: int
    t: float
    q: Array
    qdot: Array
    q_d: Array
    qdot_d: Array
    qddot_d: Array
    state: Array


@dataclass(frozen=True)
class ControllerContext:
    """What a controller may know about the task, fixed for a run.

    Attributes
    ----------
    dt : float
        Control period [s].
    reference : JointTrajectory
        The precomputed reference.
    nominal : NominalArm
        The nominal model (never the perturbed plant).
    barrier : Barrier
        The barrier at the controller's *believed* obstacle position.
    torque_limits : array (3,)
        Actuator torque limits [N m].
    velocity_limits : array (3,)
        Servo command range [rad/s].

    """

    dt: float
    reference: JointTrajectory
    nominal: NominalArm
    barrier: Barrier
    torque_limits: Array
    velocity_limits: Array


class Controller(abc.ABC):
    """Base class of all controllers.

    Subclasses set ``name`` and ``command_level`` and implement :meth:`reset` and :meth:`step`.
    """

    name: str = "controller"
    command_level: CommandLevel = "velocity"

    @abc.abstractmethod
    def reset(self, context: ControllerContext) -> None:
        """Prepare for a new run (clear internal state)."""

    @abc.abstractmethod
    def step(self, obs: Observation) -> Array:
        """Command for this control period: (3,) [rad/s] or [N m] by ``command_level``.

        The caller copies the command at once: a controller may return a view of its own
        buffer that it overwrites at the next call.
        """
