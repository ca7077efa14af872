"""The controller interface: what a controller sees each step and what it returns.

The runner owns time, noise and logging. A controller is reset once per run with a
:class:`ControllerContext` (nominal model, reference, believed obstacle, limits) and then called
once per control period with an :class:`Observation` of *measured* signals. It returns a
command at its declared level: joint-velocity commands to the torque servos [rad/s] or joint
torques [N m].

Diagnostics. A controller that knows what its safety mechanism or solver did on a step reports
it through a small protocol, and the run log carries it (``RunLog.safety_active``,
``RunLog.mpc_qp``): it names the channels of :data:`DIAGNOSTIC_CHANNELS` it reports in
:attr:`Controller.diagnostics`, says what its ``safety_active`` means in
:attr:`Controller.safety_kind`, and writes the last step's flags with
:meth:`Controller.diagnose`, which the runner calls right after every :meth:`Controller.step`.
A controller with no diagnostics (the default, ``diagnostics = ()``) is never asked.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import NamedTuple

from testbed.arm.kinematics import Barrier
from testbed.arm.model import NominalArm
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError

#: The safety mechanism acted on this step's command: a filter's constraint binds (it moved the
#: command), a safety signal is non-zero, an MPC plan rests on its obstacle rows.
SAFETY_ACTIVE = "safety_active"
#: The step solved a QP (False: it took an exact shortcut, e.g. MPC's unconstrained optimum).
MPC_QP = "mpc_qp"
#: Every per-step diagnostic channel, in the order a controller lists and writes them; each is
#: a field of the run log (``testbed.runner.log.RunLog``), one bool per step.
DIAGNOSTIC_CHANNELS: tuple[str, ...] = (SAFETY_ACTIVE, MPC_QP)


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
    One that reports diagnostics (module docstring) sets :attr:`diagnostics` and
    :attr:`safety_kind` and overrides :meth:`diagnose`.
    """

    name: str = "controller"
    command_level: CommandLevel = "velocity"
    #: The channels of :data:`DIAGNOSTIC_CHANNELS` reported after each step, in that order
    #: (fixed for the controller's life); () reports nothing.
    diagnostics: tuple[str, ...] = ()
    #: What ``safety_active`` marks, for a figure's legend ("" when it is not reported).
    safety_kind: str = ""

    @abc.abstractmethod
    def reset(self, context: ControllerContext) -> None:
        """Prepare for a new run (clear internal state)."""

    @abc.abstractmethod
    def step(self, obs: Observation) -> Array:
        """Command for this control period: (3,) [rad/s] or [N m] by ``command_level``.

        The caller copies the command at once: a controller may return a view of its own
        buffer that it overwrites at the next call.
        """

    def diagnose(self, out: Array) -> None:
        """Write the last step's flags into ``out``, bool (len(diagnostics),), in that order.

        Called by the runner right after :meth:`step`, and only when :attr:`diagnostics` is
        non-empty; it must not allocate per call where it can help it (a view of a buffer the
        step already filled, a flag it already set). Only a controller with no diagnostics
        may leave it out.

        Raises
        ------
        ControllerError
            If the controller names channels in :attr:`diagnostics` but does not write them.

        """
        if self.diagnostics:
            raise ControllerError(f"{self.name}: reports {self.diagnostics} but defines no "
                                  "diagnose(out)")
