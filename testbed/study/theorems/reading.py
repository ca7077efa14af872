"""Theorem 1's symbols read off a stored DSA-mu design: eps_s, gamma_h and the input weights.

The paper's Lemma 1 weights the residual barrier rate psi_d [m/s] by
W_s(s) = (s + lambda_s) / (eps_s (s + p_s)), so eps_s = 1 / sup_w |W_s(jw)| (p_s >> lambda_s),
and alpha(h) >= gamma_h h. Every stored DSA-mu design drives its dynamic safety state
xi' = -lambda xi + v and penalizes z_s = W_s xi, so the weight on the driving signal v is
W_s / (s + lambda), largest at DC: W_s / lambda. The designs differ in what v is
(docs/theorems.md):

- ``literal`` (``dsa_mu_literal``): v = psi = L_g h u + alpha h, a barrier rate [m/s], as in
  the paper: eps_s = lambda / W_s [m/s], gamma_h = alpha (``literal_cbf_rate``).
- ``deficiency`` (``dsa_mu``, ``dsa_mu_task``, the torque-level ones): v = theta (h_act - h), the
  activated barrier deficiency [m]. Its rate form enters the paper's psi through
  alpha(h) = gamma_h h, so eps_s = gamma_h lambda / W_s [m/s], and with no alpha of its own the
  design's only barrier rate is the leak: gamma_h = lambda.

Only the sidecar ``NAME.json`` is read (plain JSON, no matrices).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError

#: The DSA-mu designs Theorem 1 is checked on (velocity level, then torque level).
DSA_DESIGNS: tuple[str, ...] = ("dsa_mu", "dsa_mu_task", "dsa_mu_literal",
                                "paper_torque/dsa_mu", "paper_torque/dsa_mu_task")
#: The two readings of the signal that drives the dynamic safety state.
LITERAL, DEFICIENCY = "literal", "deficiency"


@dataclass(frozen=True)
class SafetyReading:
    """What a stored DSA-mu design says Theorem 1's symbols are.

    Attributes
    ----------
    design : str
        ``NAME`` or ``REGIME/NAME``.
    regime, level : str
        The design's regime and command level (``velocity`` | ``torque``).
    form : str
        :data:`LITERAL` (xi driven by psi [m/s]) or :data:`DEFICIENCY` (by theta (h_act - h)).
    leak_per_s, safety_gain : float
        lambda [1/s] and W_s of the dynamic safety state.
    gamma_h_per_s : float
        gamma_h [1/s]: alpha's rate (literal) or lambda (deficiency).
    activation_m : float or None
        h_act of the stored safety signal (None for the literal design).
    demand_weight, demand_corner : float
        W_sigma(s) = c s / (s + a) (a > 0) or c (a = 0) on the demand [m] (literal: on psi_0
        [m/s]).
    disturbance_weight, disturbance_corner : float
        W_d: a constant [rad/s] (corner 0, velocity level) or the low-pass
        gain corner / (s + corner) [u units] (torque level).
    reference_weight : float
        W_r [rad] (the position noise enters as r).
    safety_noise_weight : float or None
        W_n on the safety signal [rad] (None: the design measures none).
    velocity_noise_weight : float or None
        W_n on the velocity error [rad/s] (torque level only).
    acceleration_transform : tuple or None
        T of the torque level's u (tau = M0 (qddot_d + T u) + c0); None at the velocity level.
    mu_peak : float
        The stored mu upper bound's peak.
    certified : bool
        mu_peak < 1 (and the sidecar's own ``certified`` where it records one).

    """

    design: str
    regime: str
    level: str
    form: str
    leak_per_s: float
    safety_gain: float
    gamma_h_per_s: float
    activation_m: float | None
    demand_weight: float
    demand_corner: float
    disturbance_weight: float
    disturbance_corner: float
    reference_weight: float
    safety_noise_weight: float | None
    velocity_noise_weight: float | None
    acceleration_transform: tuple[tuple[float, ...], ...] | None
    mu_peak: float
    certified: bool

    @property
    def eps_s(self) -> float:
        """eps_s [m/s]: the psi_d per unit of z_s the safety weight admits at its peak (DC)."""
        ratio = self.leak_per_s / self.safety_gain
        return ratio if self.form == LITERAL else self.gamma_h_per_s * ratio

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready), eps_s included."""
        from dataclasses import asdict

        return asdict(self) | {"eps_s": self.eps_s}


def sidecar_path(design: str, root: Path | None = None) -> Path:
    """``root/NAME.json`` or ``root/REGIME/NAME.json`` (root: the stored controllers).

    ``paper/NAME`` is ``root/NAME.json``: the default regime's designs sit at the top.
    """
    from controllers.regime_store import regime_dir

    if root is None:
        from controllers.registry import SYNTHESIZED_DIR

        root = SYNTHESIZED_DIR
    regime, _, name = design.rpartition("/")
    folder = regime_dir(Path(root), regime) if regime else Path(root)
    return folder / f"{name}.json"


def read_design(design: str, root: Path | None = None) -> SafetyReading:
    """The :class:`SafetyReading` of a stored DSA-mu design (``NAME`` or ``REGIME/NAME``).

    Raises
    ------
    TestbedError
        If the sidecar does not exist or the design has no dynamic safety state.

    """
    path = sidecar_path(design, root)
    if not path.is_file():
        raise TestbedError(f"no stored design {design!r} ({path} does not exist)")
    side = json.loads(path.read_text())
    syn = side["synthesis"]
    weights = syn["weights"]
    safety = syn.get("safety_weights") or weights.get("safety")
    if safety is None or not str(syn.get("design", "")).startswith("dsa_mu"):
        raise TestbedError(f"{design!r} has no dynamic safety state (no safety weights): "
                           "Theorem 1 is about DSA-mu designs")
    tracking = weights["tracking"]
    literal = "safety_signal" not in side["inputs"]
    level = side["command_level"]
    torque = level == "torque"
    mu_peak = float(syn["mu_peak"])
    act = (side.get("input_params") or {}).get("safety_signal", {}).get("activation_m")
    leak = float(safety["leak"])
    return SafetyReading(
        design=design, regime=str(side.get("regime", "paper")), level=level,
        form=LITERAL if literal else DEFICIENCY, leak_per_s=leak,
        safety_gain=float(safety["gain"]),
        gamma_h_per_s=float(weights["literal_cbf_rate"]) if literal else leak,
        activation_m=None if act is None else float(act),
        demand_weight=float(safety["demand"]), demand_corner=float(safety["demand_corner"]),
        disturbance_weight=float(syn["disturbance_gain"] if torque else tracking["disturbance"]),
        disturbance_corner=float(weights["disturbance_corner"]) if torque else 0.0,
        reference_weight=float(tracking["reference"]),
        safety_noise_weight=None if literal else float(safety["noise"]),
        velocity_noise_weight=float(weights["velocity_noise"]) if torque else None,
        acceleration_transform=(tuple(tuple(float(v) for v in row)
                                      for row in syn["acceleration_transform"])
                                if torque else None),
        mu_peak=mu_peak, certified=mu_peak < 1.0 and bool(syn.get("certified", True)),
    )
