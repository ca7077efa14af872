"""Baselines that need no synthesis: velocity PD, a static repulsive law, computed torque."""

from __future__ import annotations

import numpy as np

from controllers.base import SAFETY_ACTIVE, Controller, ControllerContext, Observation
from controllers.batched import BatchedCTC, BatchedPD, BatchPolicy
from controllers.measurements import safety_signal, safety_signal_kind
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: Velocity-PD position gain [1/s]: e-folding time 50 ms, well inside the servo bandwidth.
DEFAULT_PD_GAIN = 20.0
#: Computed-torque natural frequency [rad/s] and damping ratio.
DEFAULT_CTC_OMEGA = 30.0
DEFAULT_CTC_ZETA = 1.0


def _positive(value: float, name: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise ControllerError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


class VelocityPD(Controller):
    """Velocity-level PD with feedforward: u = qdot_d + Kp (q_d - q).

    Parameters
    ----------
    kp : float
        Position gain [1/s].

    """

    name = "pd"
    command_level = "velocity"

    def __init__(self, kp: float = DEFAULT_PD_GAIN) -> None:
        self.kp = _positive(kp, "kp")

    def reset(self, context: ControllerContext) -> None:
        """Nothing to clear: the law is static."""

    def step(self, obs: Observation) -> Array:
        """Velocity command [rad/s]."""
        return obs.qdot_d + self.kp * (obs.q_d - obs.q)

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """The same law for n runs at once (:class:`controllers.batched.BatchedPD`)."""
        return BatchedPD(self.name, self.kp)


def ctc_acceleration(obs: Observation, kp: float, kd: float) -> Array:
    """Computed torque's outer loop qddot_d + kd (qdot_d - qdot) + kp (q_d - q) [rad/s^2]."""
    return obs.qddot_d + kd * (obs.qdot_d - obs.qdot) + kp * (obs.q_d - obs.q)


class ComputedTorque(Controller):
    """Computed-torque control on the nominal model.

    tau = M0(q) (qddot_d + Kd edot + Kp e) + c0(q, qdot), e = q_d - q, with Kp = w^2 and
    Kd = 2 zeta w, so the nominal error dynamics are critically damped at w.

    Parameters
    ----------
    omega : float
        Natural frequency of the error dynamics [rad/s].
    zeta : float
        Damping ratio.

    """

    name = "ctc"
    command_level = "torque"

    def __init__(self, omega: float = DEFAULT_CTC_OMEGA, zeta: float = DEFAULT_CTC_ZETA) -> None:
        omega = _positive(omega, "omega")
        zeta = _positive(zeta, "zeta")
        self.kp = omega**2
        self.kd = 2.0 * zeta * omega
        self._context: ControllerContext | None = None

    def reset(self, context: ControllerContext) -> None:
        """Keep the nominal model of the context."""
        self._context = context

    def acceleration(self, obs: Observation) -> Array:
        """The outer-loop law qddot_d + Kd edot + Kp e [rad/s^2] (:func:`ctc_acceleration`)."""
        return ctc_acceleration(obs, self.kp, self.kd)

    def step(self, obs: Observation) -> Array:
        """Joint torque [N m]."""
        if self._context is None:
            raise ControllerError("ComputedTorque.step called before reset")
        mass, bias = self._context.nominal.dynamics(obs.q, obs.qdot)
        return mass @ self.acceleration(obs) + bias

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """The same law for n runs at once (:class:`controllers.batched.BatchedCTC`)."""
        return BatchedCTC(self.name, self.kp, self.kd, n, nthread)


#: Safety-to-tracking gain ratio of the static repulsive law: beta = alpha / (1 - alpha) with
#: alpha = 0.675, the DC safety ratio of the synthesized dsa_mu (results/robustness.md).
DEFAULT_REPULSIVE_RATIO = 0.675 / (1 - 0.675)
#: Activation level of the repulsive law [m], the same h_act as dsa_mu. Tied to ``paper``'s
#: geometry (its 30 mm intrusion): on a 45 mm intrusion even 35 mm violated once in 200 runs.
#: No verdict rests on it: the matched study (:mod:`testbed.study.frontier.matched`) searches
#: each design's knob on each scenario.
DEFAULT_REPULSIVE_ACTIVATION = 0.03


class StaticRepulsive(VelocityPD):
    """The control experiment for DSA-mu: velocity PD plus a static repulsive term.

    u = qdot_d + Kp (q_d - q + beta s), with s = max(0, h_act - h) J^+ n the same safety
    signal dsa_mu measures. At steady state in the active zone the end-effector gives way by
    alpha = beta / (1 + beta) of the barrier deficiency, the same DC ratio as the synthesized
    dsa_mu, but with no synthesis, no dynamics and no robustness certificate.

    Parameters
    ----------
    kp : float
        Position gain [1/s].
    ratio : float
        beta, the safety-to-tracking gain ratio.
    activation_m : float
        h_act [m].

    """

    name = "pd_repulsive"
    command_level = "velocity"
    diagnostics = (SAFETY_ACTIVE,)

    def __init__(self, kp: float = DEFAULT_PD_GAIN, ratio: float = DEFAULT_REPULSIVE_RATIO,
                 activation_m: float = DEFAULT_REPULSIVE_ACTIVATION) -> None:
        super().__init__(kp)
        self.ratio = _positive(ratio, "ratio")
        self.activation_m = _positive(activation_m, "activation_m")
        self._context: ControllerContext | None = None
        self._active = False

    @property
    def safety_kind(self) -> str:  # type: ignore[override]
        """What ``safety_active`` marks: the repulsive term on (h below ``activation_m``)."""
        return safety_signal_kind(self.activation_m)

    def diagnose(self, out: Array) -> None:
        """``safety_active`` of the last step (out (1,)): the repulsive term was non-zero."""
        out[0] = self._active

    def reset(self, context: ControllerContext) -> None:
        """Keep the believed barrier."""
        self._context = context

    def step(self, obs: Observation) -> Array:
        """Velocity command [rad/s]."""
        if self._context is None:
            raise ControllerError("StaticRepulsive.step called before reset")
        bar = self._context.barrier
        s1, s2, s3, _ = safety_signal(obs.q, bar.centre, bar.ring_radius, self.activation_m)
        self._active = bool(s1 or s2 or s3)
        gain = self.kp * self.ratio
        return obs.qdot_d + self.kp * (obs.q_d - obs.q) + gain * np.array((s1, s2, s3))
