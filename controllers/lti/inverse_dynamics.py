"""Torque-level LTI designs: an acceleration command through the nominal inverse dynamics.

At the torque level (``actuation.level = "torque"``, docs/regimes.md) one LTI model tau -> q
cannot cover the arm over a lap: the inertia matrix M(q) changes along the path, and the
relative error of the MuJoCo linearizations against the identified model reaches 3.5 at every
frequency. The torque-level designs therefore act on the arm linearized by its *nominal*
inverse dynamics, the structure of computed torque:

    tau = M0(q) a + c0(q, qdot),   a = qddot_d + T u,   u = K(s) [e; s_safety]

so the plant the LTI controller K sees is u -> q, T/s^2 up to friction and the model error
M(q)^-1 M0(q) - I, which the +-20 % masses and inertias size. In joint coordinates that error
reaches 1.58 (M(q) is ill-conditioned, cond 113); the constant input transform
T = Mbar^-1/2 (Mbar the nominal inertia averaged along the path) makes it T^-1 (M^-1 M0) T - I,
at most 0.26 (mass-normalized coordinates). The LTI file stores K (no feedforward) with
``command_level = "torque"`` and T in ``synthesis.acceleration_transform``;
:class:`InverseDynamics` is what runs it.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.lti.executor import LTIController
from controllers.lti.spec import LTISpec
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: The key, in a design's sidecar ``synthesis``, of its input transform T (3 x 3).
TRANSFORM_KEY = "acceleration_transform"


def is_acceleration_design(spec: LTISpec) -> bool:
    """Whether ``spec`` outputs an acceleration command (run by :class:`InverseDynamics`)."""
    return spec.command_level == "torque" and TRANSFORM_KEY in spec.metadata.get("synthesis", {})


class InverseDynamics(Controller):
    """tau = M0(q) (qddot_d + T u) + c0(q, qdot), u from an acceleration-level design [N m].

    Parameters
    ----------
    inner : LTIController
        The design (no feedforward); its output u is scaled by the stored transform T
        (``synthesis.acceleration_transform``) into the acceleration a = T u [rad/s^2].

    """

    command_level = "torque"

    def __init__(self, inner: LTIController) -> None:
        if not is_acceleration_design(inner.spec):
            raise ControllerError(f"{inner.name!r} is not an acceleration-level design (a "
                                  f"torque-level sidecar with synthesis.{TRANSFORM_KEY})")
        transform = np.asarray(inner.spec.metadata["synthesis"][TRANSFORM_KEY], dtype=float)
        if transform.shape != (3, 3) or not np.all(np.isfinite(transform)):
            raise ControllerError(f"{inner.name}: {TRANSFORM_KEY} must be 3 x 3 finite numbers, "
                                  f"got shape {transform.shape}")
        self.inner, self.spec, self.name = inner, inner.spec, inner.name
        self.diagnostics, self.safety_kind = inner.diagnostics, inner.safety_kind  # its design's
        self.transform = transform
        self._context: ControllerContext | None = None

    def reset(self, context: ControllerContext) -> None:
        """Reset the design; keep the nominal model."""
        self.inner.reset(context)
        self._context = context

    def diagnose(self, out: Array) -> None:
        """The design's flags of the last step (a safety signal's ``safety_active``)."""
        self.inner.diagnose(out)

    def step(self, obs: Observation) -> Array:
        """Joint torque [N m]."""
        if self._context is None:
            raise ControllerError(f"{self.name}.step called before reset")
        accel = obs.qddot_d + self.transform @ self.inner.step(obs)
        mass, bias = self._context.nominal.dynamics(obs.q, obs.qdot)
        return np.asarray(mass @ accel + bias, dtype=float)


def lti_controller(spec: LTISpec) -> Controller:
    """The controller that runs ``spec``: :class:`InverseDynamics` for an acceleration design."""
    inner = LTIController(spec)
    return InverseDynamics(inner) if is_acceleration_design(spec) else inner
