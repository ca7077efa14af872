"""Uncertainty of the outer-loop plant and of the barrier, sized from measurements.

Delta_p: the outer loop is linearized by MuJoCo (``mjd_transitionFD``) at mass/inertia samples
(the 8 corners of +-20 % plus random interior points, masses and inertias independently) and at
several configurations along the reference. The relative error against the identified nominal
G0, E_i = G0^-1 (G_i - G0) (input multiplicative), is covered by a stable minimum-phase weight
|W_I(jw)| >= max_i sigma_max(E_i(jw)) with the toolkit's ``ucover``.

Delta_s: the barrier is linearized at the reference point nearest the obstacle. Its gradient
g(q) changes along the path near the obstacle, and a localization error e_o turns the barrier
normal by about |e_o| / ||p_e - p_o||. The relative gradient error
max ||g(q) - g(q_0)|| / ||g(q_0)|| over the arc where the safety signal can be active, plus the
3-sigma localization turn, sizes w_s.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import control as ct
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import logm

from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.arm.kinematics import Barrier, position_jacobian
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.identify import linearize_outer_loop
from testbed.design.plants import BarrierLinearization
from testbed.scenarios import Scenario

#: Grid of the uncertainty cover [rad/s]: below the 1 kHz Nyquist frequency (3142 rad/s).
COVER_GRID = np.logspace(-1, 3, 60)
#: Order of the multiplicative cover W_I.
COVER_ORDER = 2


#: Reference times [s] at which the plant family is linearized (across the whole lap).
FAMILY_TIMES: tuple[float, ...] = (1.5, 2.0, 2.5, 3.5, 5.0, 6.5)
#: Random interior mass/inertia samples per configuration, besides the 8 corners.
FAMILY_RANDOM = 4


def to_continuous(sysd: ct.StateSpace) -> ct.StateSpace:
    """Exact inverse of zero-order-hold sampling: [[A, B], [0, I]] = expm([[Ac, Bc], [0, 0]] dt)."""
    n, m = sysd.nstates, sysd.ninputs
    dt = float(sysd.dt)
    big = np.block([[sysd.A, sysd.B], [np.zeros((m, n)), np.eye(m)]])
    log = np.real(logm(big)) / dt
    return ct.ss(log[:n, :n], log[:n, n:], sysd.C, sysd.D)


@dataclass(frozen=True)
class PlantFamily:
    """Relative errors of the linearized family against the nominal, per frequency.

    Attributes
    ----------
    omega : (F,) [rad/s]; responses : (K, F, 3, 3) of the family; nominal : (F, 3, 3);
    rel_error : (K, F) sigma_max of G0^-1 (G_i - G0); labels : one string per member.

    """

    omega: Array
    responses: NDArray[np.complex128]
    nominal: NDArray[np.complex128]
    rel_error: Array
    labels: list[str]


def plant_family(nominal: ct.StateSpace, scenario: Scenario, omega: Array,
                 spread: float = 0.2, seed: int = 0,
                 linearize: Callable[..., ct.StateSpace] = linearize_outer_loop) -> PlantFamily:
    """Linearize the +-``spread`` mass/inertia family along the path, relative to ``nominal``.

    ``linearize(scenario, t, mass_scale=..., inertia_scale=...)`` is MuJoCo's linearization of
    the design plant (default: the servo-level outer loop).
    """
    rng = np.random.default_rng(seed)
    g0 = freqresp_batch(nominal, omega)
    corners = [np.array(c) for c in itertools.product([1 - spread, 1 + spread], repeat=3)]
    responses, labels = [], []
    for t in FAMILY_TIMES:
        samples = [(c, c) for c in corners] + [
            (rng.uniform(1 - spread, 1 + spread, 3), rng.uniform(1 - spread, 1 + spread, 3))
            for _ in range(FAMILY_RANDOM)
        ]
        for mass, inertia in samples:
            lin = linearize(scenario, t, mass_scale=mass, inertia_scale=inertia)
            responses.append(freqresp_batch(lin, omega))
            labels.append(f"t={t:.1f}s mass={np.round(mass, 3).tolist()} "
                          f"inertia={np.round(inertia, 3).tolist()}")
    resp = np.array(responses)
    rel = np.linalg.norm(np.linalg.solve(g0[None], resp) - np.eye(3), ord=2, axis=(2, 3))
    return PlantFamily(omega=omega, responses=resp, nominal=g0, rel_error=rel, labels=labels)


def barrier_linearization(scenario: Scenario, belief: tuple[float, float] | None = None
                          ) -> BarrierLinearization:
    """g, n_q and h at the reference point nearest the (believed) obstacle."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    barrier = Barrier(belief or scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    h = barrier.h(traj.q)
    k = int(np.argmin(h))
    q0 = traj.q[k]
    return BarrierLinearization(gradient=barrier.gradient(q0),
                                direction=barrier_direction(barrier, q0), q=q0, h=float(h[k]))


def barrier_direction(barrier: Barrier, q: Array) -> Array:
    """n_q = J^+ n: joint motion per unit end-effector motion along the barrier normal [rad/m]."""
    jac = position_jacobian(q)
    from testbed.arm.kinematics import forward_kinematics

    diff = forward_kinematics(q) - np.asarray(barrier.centre)
    normal = diff / np.linalg.norm(diff)
    return np.asarray(jac.T @ np.linalg.solve(jac @ jac.T, normal), dtype=float)


def barrier_residual(scenario: Scenario, activation_m: float, localization_std_m: float,
                     samples: int = 11) -> float:
    """w_s: relative error of the linear barrier model seen by the safety loop.

    The safety signal is computed online along n_q(q) = J^+(q) n(q), and grad h . n_q = 1 at
    every configuration, so the safety loop's gain is exact to first order everywhere; what
    the fixed-point LTI model misses is the curvature of h over the deviation the loop makes.
    Measured along the path where the signal can be active (h < h_act): for deviations
    delta in (0, h_act - h] along n_q, max |h(q + delta n_q) - h(q) - delta| / delta. A
    localization error e_o turns the normal by |e_o| / ||p_e - p_o||: 3 sigma is added.
    """
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    barrier = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    h = barrier.h(traj.q)
    worst = 0.0
    for q, hq in zip(traj.q[h < activation_m][::20], h[h < activation_m][::20], strict=True):
        n_q = barrier_direction(barrier, q)
        for delta in np.linspace(activation_m - hq, 0.0, samples, endpoint=False):
            moved = float(barrier.h(q + delta * n_q))
            worst = max(worst, abs(moved - float(hq) - delta) / delta)
    turn = 3 * localization_std_m / barrier.ring_radius
    return float(worst + turn)
