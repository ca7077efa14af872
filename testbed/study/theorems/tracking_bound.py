"""Corollary 1's e in L_inf, made a number: the peak-to-peak bound of the disturbance's error.

Corollary 1 argues ||T_zw||_inf < 1 puts W_p e in L2, and "all signals bounded" puts e in
L_inf; neither gives a number for a bounded (not finite-energy) disturbance. The sound one for
an L_inf disturbance is the L1 norm of the impulse response (:mod:`.impulse`) of the design's
certified closed loop from the disturbance to the tracking error, at Delta = 0:

- the loop is rebuilt from the stored ``NAME.plant.npz`` (P, K): the measurement e = W_r r - q
  is the joint tracking error [rad] (the controller reads it; noise-free, r = 0), and the first
  uncertainty input wd enters the plant input additively (up = u + wd + ...), exactly where a
  physical input disturbance does;
- the physical disturbance per input: tau_d / kv [rad/s] at the velocity level (the servo's
  tau = kv (up - qdot)), T^-1 M0(q)^-1 tau_d [u units] at the torque level (largest over the
  path of each row's absolute sum);
- |e_i| <= sum_j L1_ij ||d_j||_inf per joint, and the end-effector
  |dp| <= max_q sum_i ||J_p(q)[:, i]|| |e_i| over the reference path.

It is the bound of the linear, nominal loop; the physics run beside it (:mod:`.runs`) is the
nonlinear arm at nominal masses, so a run above it says the linear reading is not enough.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.robust.structure.lft import lft_lower
from testbed.arm.kinematics import position_jacobian
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study.theorems.impulse import impulse_l1
from testbed.study.theorems.reading import sidecar_path


def _activation_channels(side: dict[str, Any], blk: list[list[int]]) -> slice | None:
    """The inputs/outputs of the activation block Theta (None without a safety signal)."""
    if "safety_signal" not in side["inputs"]:
        return None
    index = 2 if side["command_level"] == "torque" else 1  # after Delta_p (and Delta_k)
    start = sum(abs(b[0]) if b[1] == 0 else b[0] for b in blk[:index])
    size = abs(blk[index][0]) if blk[index][1] == 0 else blk[index][0]
    return slice(start, start + size)


def _lft(p: ct.StateSpace, k: ct.StateSpace | Array) -> ct.StateSpace:
    """:func:`lft_lower` of a dynamic ``p`` (always a state space)."""
    out = lft_lower(p, k)
    if not isinstance(out, ct.StateSpace):
        raise TestbedError("a closed loop with states came back without them")
    return out


def _close(sys: ct.StateSpace, channels: slice, gain: float) -> ct.StateSpace:
    """``sys`` with inputs ``channels`` fed back from outputs ``channels`` times ``gain``."""
    n_in, n_out = sys.ninputs, sys.noutputs
    inp = [i for i in range(n_in) if not channels.start <= i < channels.stop] + \
        list(range(channels.start, channels.stop))
    out = [i for i in range(n_out) if not channels.start <= i < channels.stop] + \
        list(range(channels.start, channels.stop))
    size = channels.stop - channels.start
    perm = ct.ss(sys.A, sys.B[:, inp], sys.C[out], sys.D[np.ix_(out, inp)])
    return _lft(perm, gain * np.eye(size))


def error_loop(design: str, root: Path | None = None, activation: float | None = 0.0
               ) -> ct.StateSpace:
    """The closed loop from wd (3, the plant-input disturbance) to e (3) [rad].

    Delta = 0 except the activation Theta of a design with a safety signal, frozen at
    ``activation`` (0: the safety signal off, as it is away from the obstacle; None: the
    certificate's nominal theta_0).

    Raises
    ------
    TestbedError
        If the design has no input-multiplicative Delta_p block first (``hinf``).

    """
    from testbed.design.stored import load_analysis

    path = sidecar_path(design, root)
    data = load_analysis(path.parent, path.name.removesuffix(".json"))
    if data["blk"][0] != [3, 3]:
        raise TestbedError(f"{design!r} has no Delta_p block first (blk {data['blk']}): no "
                           "plant-input channel to inject the disturbance at")
    p, nmeas = data["P"], data["nmeas"]
    nz = p.noutputs - nmeas
    rows = slice(nz, nz + 3)  # e: the first three measurements
    aug = ct.ss(p.A, p.B, np.vstack([p.C[:nz], p.C[rows], p.C[nz:]]),
                np.vstack([p.D[:nz], p.D[rows], p.D[nz:]]))
    closed = _lft(aug, data["K"])
    side = json.loads(path.read_text())
    theta, first = _activation_channels(side, data["blk"]), nz
    if theta is not None and activation is not None:
        syn = side["synthesis"]
        sw = syn.get("safety_weights") or syn["weights"]["safety"]
        delta = (activation - sw["activation_nominal"]) / sw["activation_radius"]
        closed = _close(closed, theta, delta)
        first -= theta.stop - theta.start  # its outputs were among the z rows before e
    e = slice(first, first + 3)
    return ct.ss(closed.A, closed.B[:, :3], closed.C[e], closed.D[e, :3])


def disturbance_peaks(design: str, scenario: Scenario, scale: float = 1.0,
                      root: Path | None = None) -> Array:
    """||d_j||_inf of the plant-input disturbance per input (3,) [rad/s or u units]."""
    from testbed.arm.model import NominalArm, actuator_ids
    from testbed.runner.plant import nominal_arm_model

    if not scenario.disturbance.enabled:
        return np.zeros(3)
    side = json.loads(sidecar_path(design, root).read_text())
    amp = scale * np.abs(np.asarray(scenario.disturbance.amplitude, dtype=float))
    model = nominal_arm_model(scenario)
    if side["command_level"] != "torque":
        kv = np.asarray(model.actuator_gainprm[actuator_ids(model, "velocity"), 0], dtype=float)
        return np.asarray(amp / kv, dtype=float)
    t_inv = np.linalg.inv(np.asarray(side["synthesis"]["acceleration_transform"]))
    arm = NominalArm(model)
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    rows = [np.abs(t_inv @ np.linalg.inv(arm.mass_matrix(q))) @ amp for q in traj.q[::20]]
    return np.asarray(np.max(rows, axis=0), dtype=float)


@dataclass(frozen=True)
class TrackingBound:
    """Corollary 1's bound of one design on one scenario's disturbance (plain data)."""

    design: str
    l1: list[list[float]]
    disturbance_peaks: list[float]
    joint_bound_rad: list[float]
    end_effector_bound_m: float
    disturbance_scale: float

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return asdict(self)


def end_effector_bound(joint_bound: Array, scenario: Scenario) -> float:
    """The largest sum_i ||J_p(q)[:, i]|| b_i over the reference path [m]."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    cols = np.linalg.norm(position_jacobian(traj.q[::10]), axis=-2)  # (N, 3)
    return float(np.max(cols @ np.asarray(joint_bound, dtype=float)))


def tracking_bound(design: str, scenario: Scenario, *, disturbance_scale: float = 1.0,
                   root: Path | None = None) -> TrackingBound:
    """The L1 (peak-to-peak) bound of ``design``'s tracking error under ``scenario``'s disturbance.

    Parameters
    ----------
    design : str
        ``NAME`` or ``REGIME/NAME`` of a stored design with a Delta_p block (mu, DSA-mu).
    scenario : Scenario
        Its disturbance amplitudes and servo gains size the input.
    disturbance_scale : float
        Factor on the amplitudes (the falsifier's box reaches 1.2).
    root : Path, optional
        Where the designs are stored.

    """
    l1 = impulse_l1(error_loop(design, root))
    peaks = disturbance_peaks(design, scenario, disturbance_scale, root)
    joint = l1 @ peaks
    return TrackingBound(design=design, l1=l1.tolist(), disturbance_peaks=peaks.tolist(),
                         joint_bound_rad=joint.tolist(),
                         end_effector_bound_m=end_effector_bound(joint, scenario),
                         disturbance_scale=float(disturbance_scale))
