"""Torque-level LTI designs: an acceleration command through the nominal inverse dynamics.

At the torque level (``actuation.level = "torque"``, docs/regimes.md) one LTI model tau -> q
cannot cover the arm over a lap: the inertia matrix M(q) changes along the path, and the
relative error of the MuJoCo linearizations against the identified model reaches 3.5 at every
frequency. The torque-level designs therefore act on the arm linearized by its *nominal*
inverse dynamics, the structure of computed torque:

    tau = M0(q) a + c0(q, qdot),   a = qddot_d + K(s) [e; s_safety]   [rad/s^2]

so the plant the LTI controller K sees is a -> q, a double integrator up to friction and the
model error M(q)^-1 M0(q) - I, which the +-20 % masses and inertias size. The LTI file stores K
with ``feedforward = "reference_acceleration"`` (this module registers the group) and
``command_level = "torque"``; :class:`InverseDynamics` is what runs it.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.lti import LTIController
from controllers.lti_spec import LTISpec
from controllers.measurements import MEASUREMENTS, Measurement, register_measurement
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: The feedforward group of the torque-level designs: the reference acceleration qddot_d.
REFERENCE_ACCELERATION = "reference_acceleration"

if REFERENCE_ACCELERATION not in MEASUREMENTS:
    register_measurement(REFERENCE_ACCELERATION, Measurement(
        3, "rad/s^2", np.zeros((3, 6)), lambda tr: tr.qddot))


def is_acceleration_design(spec: LTISpec) -> bool:
    """Whether ``spec`` outputs an acceleration command (run by :class:`InverseDynamics`)."""
    return spec.feedforward == REFERENCE_ACCELERATION


class InverseDynamics(Controller):
    """tau = M0(q) a + c0(q, qdot) with a from an acceleration-level LTI design [N m].

    Parameters
    ----------
    inner : LTIController
        The design; its output is the acceleration command a [rad/s^2].

    """

    command_level = "torque"

    def __init__(self, inner: LTIController) -> None:
        if not is_acceleration_design(inner.spec):
            raise ControllerError(f"{inner.name!r} is not an acceleration-level design "
                                  f"(feedforward {inner.spec.feedforward!r}, expected "
                                  f"{REFERENCE_ACCELERATION!r})")
        self.inner, self.spec, self.name = inner, inner.spec, inner.name
        self._context: ControllerContext | None = None

    def reset(self, context: ControllerContext) -> None:
        """Reset the design; keep the nominal model."""
        self.inner.reset(context)
        self._context = context

    def step(self, obs: Observation) -> Array:
        """Joint torque [N m]."""
        if self._context is None:
            raise ControllerError(f"{self.name}.step called before reset")
        accel = self.inner.step(obs)
        mass, bias = self._context.nominal.dynamics(obs.q, obs.qdot)
        return np.asarray(mass @ accel + bias, dtype=float)


def lti_controller(spec: LTISpec) -> Controller:
    """The controller that runs ``spec``: :class:`InverseDynamics` for an acceleration design."""
    inner = LTIController(spec)
    return InverseDynamics(inner) if is_acceleration_design(spec) else inner
