"""What a matched-knob search is asked and what it answers: its settings and its records."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from testbed.errors import TestbedError
from testbed.study.frontier import rare

#: The default violation level p* of matched safety.
P_STAR = 1e-3

@dataclass(frozen=True)
class SearchSettings:
    """How the search is run (every field is recorded with its result).

    Attributes
    ----------
    p_star : float
        The violation level a matched knob must reach.
    confidence : float
        Confidence level of every interval.
    resolution_m, step_m : float
        Grid step of the knob and first bracketing step [m].
    lower_m, upper_m : float
        The knob range searched [m].
    block_runs, max_blocks : int
        Runs per block of the estimate, and the most blocks per knob value.
    search_runs : int
        Runs per cross-entropy iteration.
    min_hits, min_effective : int, float
        Violating runs, and their effective number (weights' (sum w)^2 / sum w^2), that a
        proposal found at another value must produce in a first block to be kept.
    seed : int
        Base campaign seed.

    """

    p_star: float = P_STAR
    confidence: float = rare.DEFAULT_LEVEL
    resolution_m: float = 5e-4
    step_m: float = 2.5e-3
    lower_m: float = 0.0
    upper_m: float = 0.08
    block_runs: int = 200
    max_blocks: int = 3
    search_runs: int = 200
    min_hits: int = 5
    min_effective: float = 20.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.p_star < 1.0:
            raise TestbedError(f"the violation level p* must be in (0, 1), got {self.p_star!r}")
        if not (0 < self.resolution_m <= self.step_m and 0 <= self.lower_m < self.upper_m):
            raise TestbedError(
                f"need 0 < resolution <= step and 0 <= lower < upper [m], got resolution "
                f"{self.resolution_m}, step {self.step_m}, range [{self.lower_m}, "
                f"{self.upper_m}]")
        for name, most in (("block_runs", 100_000), ("max_blocks", 100),
                           ("search_runs", 100_000), ("min_hits", 100_000)):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= most:
                raise TestbedError(f"{name} must be an integer in [1, {most:,}], got {value!r}")


@dataclass(frozen=True)
class KnobPoint:
    """One knob value judged against p*.

    Attributes
    ----------
    margin_m : float
        The knob value [m].
    estimate : ViolationEstimate
        Over every block run at it.
    below : bool
        Judged at or below p*.
    decided : bool
        The interval decided (else the estimate did, after ``max_blocks``).
    blocks : int
        Blocks run.
    note : str
        Why a value without an interval was judged as it was (empty otherwise).

    """

    margin_m: float
    estimate: rare.ViolationEstimate
    below: bool
    decided: bool
    blocks: int
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        out = dataclasses.asdict(self)
        out["estimate"] = self.estimate.as_dict()
        return out


@dataclass(frozen=True)
class MatchedKnob:
    """A design matched at p*: the knob, its estimate, and every value the search tried.

    Attributes
    ----------
    controller : str
    margin_m : float or None
        The smallest value judged at or below p* (None: none up to ``settings.upper_m``).
    point : KnobPoint or None
        Its judgement.
    points : tuple of KnobPoint
        Every value tried, in order.
    at_floor : bool
        The matched value is ``settings.lower_m`` (the design is safe at its knob's floor).
    runs : int
        Runs behind the search (cross-entropy and blocks, reused campaigns included).
    settings : SearchSettings
    proposals : list of dict
        The cross-entropy searches: the knob value, whether a violation was reached, the trace.
    campaigns : list of dict
        Every campaign read: folder, campaign seed, runs, code.

    """

    controller: str
    margin_m: float | None
    point: KnobPoint | None
    points: tuple[KnobPoint, ...]
    at_floor: bool
    runs: int
    settings: SearchSettings
    proposals: list[dict[str, Any]]
    campaigns: list[dict[str, Any]]

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return {"controller": self.controller, "margin_m": self.margin_m,
                "point": None if self.point is None else self.point.as_dict(),
                "points": [p.as_dict() for p in self.points], "at_floor": self.at_floor,
                "runs": self.runs, "settings": dataclasses.asdict(self.settings),
                "proposals": self.proposals, "campaigns": self.campaigns}
