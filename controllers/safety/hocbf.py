"""The torque-level cascade: computed torque behind a high-order CBF (relative degree 2).

At the torque level the barrier h(q) has relative degree 2 in the command: hdot = g^T qdot,
hddot = g^T qddot + qdot^T H qdot (g = grad h, H its Hessian), and qddot = a through the
nominal inverse dynamics tau = M0(q) a + c0(q, qdot). The high-order CBF (Xiao & Belta's
HOCBF with linear class-K functions; equivalently an exponential CBF with poles -alpha1,
-alpha2) asks

    psi_1 = hdot + alpha_1 h_m >= 0,   psi_1dot + alpha_2 psi_1 >= 0
    <=>  g^T a >= -(qdot^T H qdot + (alpha_1 + alpha_2) hdot + alpha_1 alpha_2 h_m),

h_m = h - d_m (the believed barrier less a distance margin). The filter is the closed-form
projection of the computed-torque acceleration a_nom = qddot_d + Kd edot + Kp e onto that
half-space (one constraint: no QP solver), then tau = M0 a + c0. Gains: alpha_1 = alpha_2 =
10 1/s (both poles at -10 1/s, a 0.1 s settling of h towards the boundary, slower than the
30 rad/s tracking loop so the filter and CTC do not fight), d_m = 1 cm (2 sigma of `paper`'s
5 mm belief error, as ``mu_cbf``'s). qdot^T H qdot is the central difference of g along qdot.
It reports ``safety_active`` (:mod:`controllers.base`): the steps counted in ``active_steps``,
where the half-space moved a_nom.
"""

from __future__ import annotations

import numpy as np

from controllers.base import SAFETY_ACTIVE, ControllerContext, Observation
from controllers.baselines import ComputedTorque
from controllers.safety.cbf.filter import DEFAULT_DISTANCE_MARGIN
from testbed.arm.kinematics import Barrier
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: Class-K gains of the HOCBF [1/s] (poles of the barrier's second-order dynamics).
DEFAULT_ALPHA_1 = 10.0
DEFAULT_ALPHA_2 = 10.0
#: Step of the central difference of grad h along qdot [s].
CURVATURE_STEP = 1e-4


class HOCBFComputedTorque(ComputedTorque):
    """``ctc_hocbf``: computed torque with its acceleration filtered by a relative-degree-2 CBF.

    Parameters
    ----------
    alpha_1, alpha_2 : float
        Class-K gains [1/s].
    distance_margin : float
        d_m [m], subtracted from the believed barrier.

    """

    name = "ctc_hocbf"
    diagnostics = (SAFETY_ACTIVE,)
    safety_kind = "HOCBF constraint binding"

    def __init__(self, alpha_1: float = DEFAULT_ALPHA_1, alpha_2: float = DEFAULT_ALPHA_2,
                 distance_margin: float = DEFAULT_DISTANCE_MARGIN) -> None:
        super().__init__()
        for value, label in ((alpha_1, "alpha_1"), (alpha_2, "alpha_2")):
            if not (np.isfinite(value) and value > 0):
                raise ControllerError(f"{label} must be a positive gain [1/s], got {value!r}")
        if not (np.isfinite(distance_margin) and distance_margin >= 0):
            raise ControllerError(f"distance_margin must be >= 0 [m], got {distance_margin!r}")
        self.alpha_1, self.alpha_2 = float(alpha_1), float(alpha_2)
        self.distance_margin = float(distance_margin)
        self.active_steps = 0
        self.active = False  # the constraint moved a_nom on the last step
        self._barrier: Barrier | None = None

    def reset(self, context: ControllerContext) -> None:
        """Keep the nominal model and the believed barrier; zero the activity count."""
        super().reset(context)
        self._barrier = context.barrier
        self.active_steps, self.active = 0, False

    def safe_acceleration(self, a_nom: Array, q: Array, qdot: Array) -> Array:
        """The projection of ``a_nom`` [rad/s^2] onto {g^T a >= b} (module docstring)."""
        if self._barrier is None:
            raise ControllerError(f"{self.name}.step called before reset")
        h, g = self._barrier.value_and_gradient(q)
        ahead = self._barrier.value_and_gradient(q + CURVATURE_STEP * qdot)[1]
        behind = self._barrier.value_and_gradient(q - CURVATURE_STEP * qdot)[1]
        curvature = float((ahead - behind) @ qdot) / (2 * CURVATURE_STEP)
        hdot = float(g @ qdot)
        h_m = float(h) - self.distance_margin
        bound = -(curvature + (self.alpha_1 + self.alpha_2) * hdot
                  + self.alpha_1 * self.alpha_2 * h_m)
        slack = float(g @ a_nom) - bound
        self.active = not slack >= 0  # NaN (a diverged run) counts as acting, as below
        if not self.active:
            return a_nom
        self.active_steps += 1
        return a_nom - slack * g / float(g @ g)

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step (out (1,))."""
        out[0] = self.active

    def step(self, obs: Observation) -> Array:
        """Joint torque [N m]."""
        if self._context is None:
            raise ControllerError(f"{self.name}.step called before reset")
        mass, bias = self._context.nominal.dynamics(obs.q, obs.qdot)
        return mass @ self.safe_acceleration(self.acceleration(obs), obs.q, obs.qdot) + bias
