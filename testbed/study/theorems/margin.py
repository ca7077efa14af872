"""Theorem 1's practical margin eps_s w_max / sqrt(2 gamma_h) of a stored DSA-mu design [m].

Lemma 1 and Theorem 1 of the paper: mu < 1 gives ||z_s||_2 <= ||w||_2 <= w_max, hence
||psi_d||_2 <= eps_s w_max, and the comparison lemma with alpha(h) >= gamma_h h turns that into
h(t) >= -eps_s w_max / sqrt(2 gamma_h) for every t (1 / sqrt(2 gamma_h) is the L2-to-peak
gain of 1 / (s + gamma_h)). The symbols are read off the design
(:mod:`~testbed.study.theorems.reading`) and the scenario
(:mod:`~testbed.study.theorems.exogenous`); what each reading assumes, and where the paper's
chain is not sound, is in docs/theorems.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study.theorems.exogenous import BELIEF_SIGMAS, ExogenousNorms, exogenous_norms
from testbed.study.theorems.reading import SafetyReading, read_design


def practical_margin(eps_s: float, w_max: float, gamma_h: float, gain: float = 1.0) -> float:
    """The margin gain eps_s w_max / sqrt(2 gamma_h) [m] (gain: the performance level, <= 1).

    Raises
    ------
    TestbedError
        If gamma_h <= 0 or a factor is negative or not a number.

    """
    values = (eps_s, w_max, gain)
    if not gamma_h > 0 or any(not v >= 0 for v in values):
        raise TestbedError(f"the margin needs gamma_h > 0 and eps_s, w_max, gain >= 0, got "
                           f"gamma_h={gamma_h!r}, eps_s={eps_s!r}, w_max={w_max!r}, "
                           f"gain={gain!r}")
    return gain * eps_s * w_max / math.sqrt(2.0 * gamma_h)


@dataclass(frozen=True)
class PracticalMargin:
    """Theorem 1's margin of one design on one scenario, with what it rests on.

    ``premise`` says whether the theorem applies at all (the design's mu < 1).
    """

    reading: SafetyReading
    norms: ExogenousNorms
    scenario: str
    activation_m: float | None
    disturbance_scale: float
    margin_m: float

    @property
    def premise(self) -> bool:
        """Whether mu < 1: the theorem's hypothesis."""
        return self.reading.certified

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        r = self.reading
        return {"design": r.design, "regime": r.regime, "scenario": self.scenario,
                "form": r.form, "eps_s": r.eps_s, "gamma_h_per_s": r.gamma_h_per_s,
                "w_max": self.norms.w_max, "margin_m": self.margin_m,
                "activation_m": self.activation_m, "disturbance_scale": self.disturbance_scale,
                "mu_peak": r.mu_peak, "premise": self.premise, "reading": r.as_dict(),
                "norms": self.norms.as_dict()}


def theorem1_margin(design: str, scenario: Scenario, *, activation_m: float | None = None,
                    disturbance_scale: float = 1.0, belief_sigmas: float = BELIEF_SIGMAS,
                    root: Path | None = None) -> PracticalMargin:
    """The practical margin of stored design ``design`` on ``scenario``.

    Parameters
    ----------
    design : str
        ``NAME`` or ``REGIME/NAME`` of a stored DSA-mu design.
    scenario : Scenario
        The experiment whose exogenous inputs size w_max (its own regime's).
    activation_m : float, optional
        h_act [m] (the knob value the design runs at); default its stored one.
    disturbance_scale : float
        Factor on the disturbance amplitudes (the falsifier's box: up to 1.2).
    belief_sigmas : float
        The belief error reported beside w_max, in standard deviations.
    root : Path, optional
        Where the designs are stored (default ``controllers/synthesized``).

    """
    reading = read_design(design, root)
    act = reading.activation_m if activation_m is None else float(activation_m)
    norms = exogenous_norms(reading, scenario, activation_m=act,
                            disturbance_scale=disturbance_scale, belief_sigmas=belief_sigmas)
    margin = practical_margin(reading.eps_s, norms.w_max, reading.gamma_h_per_s)
    return PracticalMargin(reading, norms, scenario.name, act, float(disturbance_scale), margin)
