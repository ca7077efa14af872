"""w_max: the L2 norm of a scenario's exogenous inputs as a DSA-mu design normalizes them.

The certificate mu < 1 bounds ||z||_2 <= ||w||_2 for the *normalized* exogenous inputs w of the
design's generalized plant, each physical signal divided by its input weight. Over the run
[0, T] (causality: the bound holds on every truncation) the scenario's own signals are:

- **demand** sigma: the reference's activated deficiency max(0, h_act - h_b(q_ref)) [m] at the
  believed obstacle, through W_sigma^-1 (W_sigma = c s / (s + a): sigma = v / c + (a / c) int v);
  for ``dsa_mu_literal`` the reference's own barrier dynamics psi_0 = dh/dt + alpha h [m/s];
- **disturbance** d: the Sec. V torque as the servo sees it, tau_d / kv [rad/s], over W_d
  (velocity level), or T^-1 M0(q_ref)^-1 tau_d [u units] through the low-pass W_d's inverse
  (torque level; its jump at the window's start is one control period long);
- **sensor noise**: the position noise (as the reference perturbation r, over W_r), its share of
  the safety signal while it is active, ||n_q|| ||g|| sigma_q (over W_n), and at the torque
  level the velocity noise (over its W_n).

The obstacle belief error has no input of its own in any SAGP: it reaches the controller only
as an offset of the safety signal, n_q eps while active, which the certificate admits only as
W_n n. :attr:`ExogenousNorms.belief_equivalent` is that offset normalized like noise: it says
how far outside the certified ball the belief error lies.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from testbed.arm.kinematics import Barrier
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.scenarios import Scenario
from testbed.study.theorems.reading import LITERAL, SafetyReading

#: The falsifier's default belief bound [sigmas per axis] (testbed.study.falsify.space).
BELIEF_SIGMAS = 3.0


@dataclass(frozen=True)
class ExogenousNorms:
    """L2 norms [s^0.5] of the normalized exogenous inputs over the run, and w_max.

    ``active_s`` is how long the reference's demand is positive; ``belief_equivalent`` the
    belief error of ``belief_sigmas`` standard deviations along the normal, normalized as
    safety-signal noise (None for a design without a safety signal): outside w_max.
    """

    demand: float
    disturbance: float
    position_noise: float
    safety_noise: float
    velocity_noise: float
    horizon_s: float
    active_s: float
    belief_equivalent: float | None
    belief_sigmas: float

    @property
    def w_max(self) -> float:
        """The root sum of squares of the in-box inputs (the belief error is not one)."""
        return math.sqrt(self.demand**2 + self.disturbance**2 + self.position_noise**2
                         + self.safety_noise**2 + self.velocity_noise**2)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready), w_max included."""
        return asdict(self) | {"w_max": self.w_max}


def l2(x: Array, dt: float = CONTROL_PERIOD_S) -> float:
    """sqrt(sum_k ||x_k||^2 dt): the L2 norm of a sampled signal (N,) or (N, m)."""
    return float(math.sqrt(float(np.sum(np.square(x))) * dt))


def through_inverse(v: Array, weight: float, corner: float, dt: float = CONTROL_PERIOD_S
                    ) -> Array:
    """The input sigma = W^-1 v of W = c s / (s + a) (v / c + (a / c) int v) or of W = c."""
    v = np.asarray(v, dtype=float)
    return v / weight + (corner / weight) * np.cumsum(v, axis=0) * dt if corner > 0 else v / weight


def demand_signal(reading: SafetyReading, scenario: Scenario,
                  activation_m: float | None = None) -> tuple[Array, Array]:
    """(t, v): the design's demand along the reference at the believed obstacle [m or m/s]."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    ob = scenario.obstacle
    centre = np.asarray(scenario.obstacle_centre) + np.asarray(ob.belief_offset_m)
    h = Barrier((float(centre[0]), float(centre[1])), ob.radius, ob.safety_distance).h(traj.q)
    if reading.form == LITERAL:
        return traj.t, np.gradient(h, traj.t) + reading.gamma_h_per_s * h
    h_act = reading.activation_m if activation_m is None else activation_m
    return traj.t, np.maximum(0.0, float(h_act or 0.0) - h)


def disturbance_signal(reading: SafetyReading, scenario: Scenario, t: Array,
                       scale: float = 1.0) -> Array:
    """The normalized disturbance (N, 3): tau_d / kv / W_d, or W_d^-1 T^-1 M0^-1 tau_d."""
    from testbed.arm.model import NominalArm, actuator_ids
    from testbed.runner.plant import nominal_arm_model

    tau = scale * scenario.disturbance.torque(t)
    model = nominal_arm_model(scenario)
    if reading.level != "torque":
        kv = np.asarray(model.actuator_gainprm[actuator_ids(model, "velocity"), 0], dtype=float)
        return np.asarray(tau / kv / reading.disturbance_weight, dtype=float)
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    arm, t_inv = NominalArm(model), np.linalg.inv(np.asarray(reading.acceleration_transform))
    busy = np.flatnonzero(np.any(tau != 0.0, axis=1))
    d = np.zeros_like(tau)
    for k in busy:
        d[k] = t_inv @ np.linalg.solve(arm.mass_matrix(traj.q[k]), tau[k])
    rate = np.vstack([d[:1], np.diff(d, axis=0)]) / CONTROL_PERIOD_S
    corner = reading.disturbance_corner
    return np.asarray((rate + corner * d) / (reading.disturbance_weight * corner), dtype=float)


def exogenous_norms(reading: SafetyReading, scenario: Scenario, *,
                    activation_m: float | None = None, disturbance_scale: float = 1.0,
                    belief_sigmas: float = BELIEF_SIGMAS) -> ExogenousNorms:
    """The :class:`ExogenousNorms` of ``scenario`` for ``reading``'s design.

    Parameters
    ----------
    reading : SafetyReading
        The design (its weights normalize the signals).
    scenario : Scenario
        The experiment: path, believed obstacle, disturbance, sensor noise.
    activation_m : float, optional
        h_act [m] (the knob); default the design's own.
    disturbance_scale : float
        Factor on the disturbance amplitudes (the falsifier's box reaches 1.2).
    belief_sigmas : float
        The belief error of :attr:`ExogenousNorms.belief_equivalent`, in standard deviations.

    """
    from testbed.design.uncertainty import barrier_linearization

    t, v = demand_signal(reading, scenario, activation_m)
    sigma = through_inverse(v, reading.demand_weight, reading.demand_corner)
    horizon = float(t[-1] - t[0] + CONTROL_PERIOD_S)
    active = float(np.count_nonzero(v > 0) * CONTROL_PERIOD_S) if reading.form != LITERAL \
        else 0.0
    noise = scenario.noise
    position = math.sqrt(3.0 * horizon) * noise.q_std / reading.reference_weight
    safety, belief = 0.0, None
    if reading.safety_noise_weight is not None:
        bar = barrier_linearization(scenario)
        loop = float(np.linalg.norm(bar.direction) * np.linalg.norm(bar.gradient))
        safety = math.sqrt(active) * loop * noise.q_std / reading.safety_noise_weight
        std = scenario.obstacle.belief_error_std_m
        belief = (math.sqrt(active) * float(np.linalg.norm(bar.direction)) * belief_sigmas * std
                  / reading.safety_noise_weight)
    velocity = (0.0 if reading.velocity_noise_weight is None else
                math.sqrt(3.0 * horizon) * noise.qdot_std / reading.velocity_noise_weight)
    return ExogenousNorms(
        demand=l2(sigma), disturbance=l2(disturbance_signal(reading, scenario, t,
                                                            disturbance_scale)),
        position_noise=position, safety_noise=safety, velocity_noise=velocity,
        horizon_s=horizon, active_s=active, belief_equivalent=belief,
        belief_sigmas=float(belief_sigmas))
