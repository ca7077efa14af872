"""The falsifier's search space: a scenario's uncertainty box, every dimension named.

A point of the box is one *fixed* realization, expressed as a plain scenario so that ``run
--scenario-file`` replays it:

=======================  ==================================================================
``mass_scale[i]``        link i+1 mass factor, in [1 - spread, 1 + spread] of a ``sampled``
                         scenario (fixed at the given factor for ``fixed``, 1 for ``none``);
                         the candidate sets ``uncertainty.mode = "fixed"``
``inertia_scale[i]``     link i+1 rotational-inertia factor, the same range
``belief_error_m[j]``    error of the believed obstacle centre, axis j (x, y) [m], within
                         +-``belief_sigmas`` (default 3) times ``belief_error_std_m``; the
                         candidate sets ``belief_error_std_m = 0`` and adds it to
                         ``belief_offset_m``
``disturbance_scale``    factor on the three disturbance amplitudes, default [0.8, 1.2]
``disturbance_phase[i]`` shift of joint i+1's disturbance phase [rad], default [-pi, pi]
=======================  ==================================================================

A dimension whose range is empty (no spread, no belief error, disturbance off) is named and
held at its value, not searched. The sensor-noise stream is *held fixed*: every candidate is
run with the same realization seed (``noise_seed``, default 0, the ``run`` command's default
seed), which with the fixed fields above draws only the noise.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from testbed.arm.types import Array
from testbed.errors import ScenarioError
from testbed.scenarios import Scenario
from testbed.scenarios.resolve import DEFAULT_BASE

#: Default range of the disturbance amplitude factor.
DISTURBANCE_SCALE_RANGE = (0.8, 1.2)
#: Default half-range of the disturbance phase shifts [rad].
PHASE_RANGE_RAD = math.pi
#: Default bound of the belief error, in standard deviations of ``belief_error_std_m``.
BELIEF_SIGMAS = 3.0


@dataclass(frozen=True)
class Dimension:
    """One named dimension of the box: [low, high] in its unit, and its nominal value."""

    name: str
    low: float
    high: float
    nominal: float
    unit: str

    @property
    def searched(self) -> bool:
        """Whether the range is non-empty (else the value is held at ``low``)."""
        return self.high > self.low


@dataclass(frozen=True)
class SearchSpace:
    """The uncertainty box of ``base`` and how a point of it becomes a plain scenario.

    Build it with :meth:`of`. Points are given in unit coordinates, x in [0, 1] per searched
    dimension (what the optimizers see), or as ``{name: value}`` in physical units.
    """

    base: Scenario
    dimensions: tuple[Dimension, ...]
    noise_seed: int
    belief_sigmas: float
    disturbance_scale: tuple[float, float]
    phase_range_rad: float

    @classmethod
    def of(cls, base: Scenario, *, belief_sigmas: float = BELIEF_SIGMAS,
           disturbance_scale: tuple[float, float] = DISTURBANCE_SCALE_RANGE,
           phase_range_rad: float = PHASE_RANGE_RAD, noise_seed: int = 0) -> SearchSpace:
        """The box of ``base`` with the stated belief, disturbance and phase bounds."""
        lo, hi = (float(v) for v in disturbance_scale)
        if not (0 <= lo <= 1 <= hi and math.isfinite(hi)):
            raise ScenarioError(f"disturbance scale range must satisfy 0 <= low <= 1 <= high, "
                                f"got {disturbance_scale!r}")
        if not (belief_sigmas >= 0 and math.isfinite(belief_sigmas)):
            raise ScenarioError(f"belief bound must be >= 0 sigmas, got {belief_sigmas!r}")
        if not (0 <= phase_range_rad <= math.pi):
            raise ScenarioError(f"phase range must be in [0, pi] rad, got {phase_range_rad!r}")
        if isinstance(noise_seed, bool) or not isinstance(noise_seed, int) or noise_seed < 0:
            raise ScenarioError(f"noise seed must be an integer >= 0, got {noise_seed!r}")
        dims = _scale_dimensions(base) + _belief_dimensions(base, belief_sigmas)
        on = base.disturbance.enabled
        dims.append(Dimension("disturbance_scale", lo if on else 1.0, hi if on else 1.0, 1.0,
                              "-"))
        r = phase_range_rad if on else 0.0
        dims += [Dimension(f"disturbance_phase[{i}]", -r, r, 0.0, "rad") for i in range(3)]
        return cls(base, tuple(dims), noise_seed, float(belief_sigmas), (lo, hi),
                   float(phase_range_rad))

    @property
    def searched(self) -> list[Dimension]:
        """The dimensions the optimizer moves, in order."""
        return [d for d in self.dimensions if d.searched]

    def nominal_unit(self) -> Array:
        """The nominal draw (unit scales, no belief error, the scenario's disturbance) in x."""
        return np.array([(d.nominal - d.low) / (d.high - d.low) for d in self.searched])

    def values(self, x: Array) -> dict[str, float]:
        """Physical values of every dimension for unit coordinates ``x`` (clipped to [0, 1])."""
        x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
        if x.shape != (len(self.searched),):
            raise ScenarioError(f"a point has {len(self.searched)} unit coordinates, got shape "
                                f"{x.shape}")
        out = {d.name: d.low for d in self.dimensions}
        for d, xi in zip(self.searched, x, strict=True):
            out[d.name] = float(d.low + xi * (d.high - d.low))
        return out

    def scenario(self, values: Mapping[str, float], name: str) -> Scenario:
        """The plain scenario of one point: fixed scales, fixed belief, fixed disturbance."""
        b = self.base
        v = [float(values[d.name]) for d in self.dimensions]
        offset = np.asarray(b.obstacle.belief_offset_m) + np.array(v[6:8])
        dist = b.disturbance
        return dataclasses.replace(
            b, name=name,
            uncertainty=dataclasses.replace(b.uncertainty, mode="fixed",
                                            mass_scale=(v[0], v[1], v[2]),
                                            inertia_scale=(v[3], v[4], v[5])),
            obstacle=dataclasses.replace(b.obstacle, belief_error_std_m=0.0,
                                         belief_offset_m=tuple(offset)),
            disturbance=dataclasses.replace(
                dist, amplitude=tuple(np.asarray(dist.amplitude) * v[8]),
                phase=tuple(np.asarray(dist.phase) + np.array(v[9:12]))),
        )

    def describe(self) -> list[dict[str, Any]]:
        """Plain data of every dimension (JSON-ready)."""
        return [dataclasses.asdict(d) | {"searched": d.searched} for d in self.dimensions]


def _scale_dimensions(base: Scenario) -> list[Dimension]:
    unc = base.uncertainty
    dims = []
    for field in ("mass_scale", "inertia_scale"):
        for i in range(3):
            if unc.mode == "sampled":
                lo, hi, nom = 1.0 - unc.spread, 1.0 + unc.spread, 1.0
            else:
                lo = hi = nom = float(getattr(unc, field)[i]) if unc.mode == "fixed" else 1.0
            dims.append(Dimension(f"{field}[{i}]", lo, hi, nom, "-"))
    return dims


def _belief_dimensions(base: Scenario, sigmas: float) -> list[Dimension]:
    r = sigmas * base.obstacle.belief_error_std_m
    return [Dimension(f"belief_error_m[{j}]", -r, r, 0.0, "m") for j in range(2)]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ScenarioError(f"a scenario value {value!r} cannot be written to TOML")
        return repr(value)  # the shortest form that reads back to the same float
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ScenarioError(f"a scenario value of type {type(value).__name__} has no TOML form")


def scenario_toml(scenario: Scenario, comments: list[str]) -> str:
    """A TOML scenario file holding every field of ``scenario`` (on base ``nominal``).

    Every field is written, so the file does not depend on what a registered scenario holds
    later; floats are written in their shortest round-trip form, so reading the file back
    gives ``scenario`` bit for bit (checked by the caller, :func:`check_replayable`).
    """
    lines = [f"# {c}" for c in comments] + [f"base = {_toml_value(DEFAULT_BASE)}"]
    tables = []
    for key, value in scenario.to_dict().items():
        if isinstance(value, dict):
            body = [f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None]
            tables += ["", f"[{key}]", *body]
        elif value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines + tables) + "\n"


def check_replayable(scenario: Scenario, text: str) -> None:
    """Raise ScenarioError unless the TOML ``text`` reads back to ``scenario`` exactly."""
    import tempfile
    from pathlib import Path

    from testbed.scenarios.resolve import load_scenario_file

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "candidate.toml"
        path.write_text(text, encoding="utf-8")
        back = load_scenario_file(path)
    if back.to_dict() != scenario.to_dict():
        raise ScenarioError(f"the TOML of scenario {scenario.name!r} does not read back to it; "
                            f"expected {scenario.to_dict()}, got {back.to_dict()}")
