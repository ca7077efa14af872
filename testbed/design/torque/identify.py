"""The torque-level plant from data: motor torque tau to joint angle q, friction included.

At the torque level (``actuation.level = "torque"``) the servos are off and the designs command
the motors. Identification follows Sec. III-C as the velocity level does
(:mod:`testbed.design.identify`), with the loop closed by computed torque on the nominal
model (the arm alone is a double integrator and would drift away from the path) and a torque PRBS
added: tau = M0(q) (qddot_d + Kd (qdot_d - qdot) + Kp (q_d - q)) + c0(q, qdot) + e. The
difference against the unexcited run gives the torque deviation du (the PRBS and the feedback's
answer to it) and the position increment; N4SID identifies the stable map du -> d_k =
(q_{k+1} - q_k)/dt (order 3: the joint velocities, their slow poles set by the damping and
Coulomb friction of the path) and the integrators are appended exactly, the same grey box as
:func:`testbed.design.identify.identify_outer_loop`. Data are noise free (nominal plant, no
sensor noise), so closing the loop does not bias the subspace estimate.
"""

from __future__ import annotations

from typing import Literal

import control
import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.baselines import ctc_acceleration
from controllers.robust.errors import SynthesisError
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array
from testbed.design.identify import (
    DEFAULT_HOLD,
    DEFAULT_WINDOW,
    IdentificationData,
    excitation_runs,
    identification_scenario,
    identify_outer_loop,
)
from testbed.scenarios import Scenario

#: PRBS amplitude on the motor torque [N m] (against 20-60 N m limits): at 0.5 N m Coulomb
#: friction took a larger share of the response (error 39 % instead of 19 % at 1.8 rad/s).
TORQUE_AMPLITUDE = 2.0
#: Bandwidth of the stabilizing computed-torque loop during identification [rad/s].
IDENT_OMEGA = 10.0


class TorqueExcitation(Controller):
    """Computed torque on the nominal model plus a torque excitation e[k] [N m]."""

    name = "torque_excitation"
    command_level = "torque"

    def __init__(self, signal: Array, omega: float = IDENT_OMEGA,
                 at: Literal["torque", "acceleration"] = "torque") -> None:
        self.signal = np.asarray(signal, dtype=float)
        self.kp, self.kd = omega**2, 2.0 * omega
        self.at = at
        self._context: ControllerContext | None = None

    def reset(self, context: ControllerContext) -> None:
        """Keep the nominal model; check the signal covers the run."""
        if len(self.signal) < len(context.reference.t) - 1:
            raise SynthesisError(f"excitation has {len(self.signal)} samples, the run needs "
                                 f"{len(context.reference.t) - 1}")
        self._context = context

    def step(self, obs: Observation) -> Array:
        """Joint torque [N m]."""
        assert self._context is not None
        mass, bias = self._context.nominal.dynamics(obs.q, obs.qdot)
        accel = ctc_acceleration(obs, self.kp, self.kd)
        if self.at == "acceleration":
            return mass @ (accel + self.signal[obs.k]) + bias
        return mass @ accel + bias + self.signal[obs.k]


def collect_torque_data(scenario: Scenario, *, window: tuple[float, float] = DEFAULT_WINDOW,
                        amplitude: float = TORQUE_AMPLITUDE, hold: int = DEFAULT_HOLD,
                        seed: int = 0, at: Literal["torque", "acceleration"] = "torque"
                        ) -> IdentificationData:
    """Run the excitation on the regime's nominal plant and cut the window.

    ``at = "torque"``: the PRBS is added to the torque [N m] and du is the torque deviation;
    ``"acceleration"``: it is added to the acceleration command a [rad/s^2] of the law
    tau = M0 a + c0, and du is the deviation of a (the excitation and the PD's answer).
    """
    signal, law, excited, baseline = excitation_runs(
        identification_scenario(scenario), window, lambda s: TorqueExcitation(s, at=at),
        amplitude=amplitude, hold=hold, seed=seed, what="torque identification")
    dq = excited.log.q - baseline.log.q
    dt = CONTROL_PERIOD_S
    k0, k1 = int(round(window[0] / dt)), int(round(window[1] / dt))
    if at == "acceleration":
        dqdot = excited.log.qdot - baseline.log.qdot
        du = signal[k0:k1] - law.kd * dqdot[k0:k1] - law.kp * dq[k0:k1]
    else:
        du = excited.log.u[k0:k1] - baseline.log.u[k0:k1]
    return IdentificationData(t=excited.log.t[k0:k1], du=du,
                              increment=(dq[k0 + 1:k1 + 1] - dq[k0:k1]) / dt)


def identify_torque_plant(scenario: Scenario) -> control.StateSpace:
    """N4SID model tau -> q at the control period (3 velocity modes + 3 integrators)."""
    if scenario.actuation.level != "torque":
        raise SynthesisError(f"{scenario.name!r} is not at the torque level")
    return identify_outer_loop(collect_torque_data(scenario))
