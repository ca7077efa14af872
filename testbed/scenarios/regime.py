"""The regime of a scenario: the settings a design depends on (command level, servo gains, lap).

A stored design is valid for the plant it was identified on. Masses, disturbance, noise and the
obstacle are what a design must be robust to; the command level (``actuation.level``), the
servo stiffness (``actuation.kv_scale``) and the lap time (``path.period_s``) are what it was
designed *for*. Those three make the regime; its name is the registered regime's
(``paper``, ``paper_soft``, ``paper_fast``, ``paper_torque``) where the settings match one, else
a name spelled out from them (``velocity_kv0.3_lap6s``, ``torque_lap2s``). At the torque level
the servos are off, so kv does not enter the regime. docs/regimes.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from testbed.arm.types import CommandLevel
from testbed.errors import ScenarioError
from testbed.scenarios.registry import REGIME_VARIANTS, SCENARIOS
from testbed.scenarios.spec import Scenario

#: The regime of every scenario before regimes existed, and of the stored default designs.
DEFAULT_REGIME = "paper"
#: Relative tolerance of the kv scale and lap time when a scenario is matched to a named regime.
MATCH_RTOL = 1e-9


@dataclass(frozen=True)
class Regime:
    """The design-relevant settings of a scenario.

    Attributes
    ----------
    level : {"velocity", "torque"}
        ``actuation.level``.
    kv_scale : float or None
        ``actuation.kv_scale`` at the velocity level; None at the torque level (servos off).
    period_s : float
        ``path.period_s``, the lap time [s].

    """

    level: CommandLevel
    kv_scale: float | None
    period_s: float

    def matches(self, other: Regime) -> bool:
        """Same level, and kv scale and lap time equal to :data:`MATCH_RTOL`."""
        def close(a: float | None, b: float | None) -> bool:
            return a is b or (a is not None and b is not None
                              and abs(a - b) <= MATCH_RTOL * max(abs(a), abs(b)))

        return (self.level == other.level and close(self.kv_scale, other.kv_scale)
                and close(self.period_s, other.period_s))

    @property
    def spelled(self) -> str:
        """The name spelled out from the settings (``velocity_kv0.03_lap6s``)."""
        kv = "" if self.kv_scale is None else f"_kv{self.kv_scale:g}"
        return f"{self.level}{kv}_lap{self.period_s:g}s"

    @property
    def name(self) -> str:
        """The registered regime's name if the settings match one, else :attr:`spelled`."""
        for name in REGIME_VARIANTS:
            if self.matches(regime_of(SCENARIOS.get(name))):
                return name
        return self.spelled


def regime_of(scenario: Scenario) -> Regime:
    """The regime of ``scenario``."""
    level = scenario.actuation.level
    kv = None if level == "torque" else float(scenario.actuation.kv_scale)
    return Regime(level=level, kv_scale=kv, period_s=float(scenario.path.period_s))


def regime_name(scenario: Scenario) -> str:
    """The name of ``scenario``'s regime (:attr:`Regime.name`)."""
    return regime_of(scenario).name


def regime_scenario(name: str) -> Scenario:
    """The registered scenario a named regime is synthesized on (``paper_soft`` for ``paper_soft``).

    Raises ScenarioError for a name that is not a registered regime; for any other settings,
    synthesize on the scenario itself (``synthesize --scenario``).
    """
    if name not in REGIME_VARIANTS:
        raise ScenarioError(f"unknown regime {name!r}; valid: {', '.join(REGIME_VARIANTS)} "
                            "(or synthesize --scenario S for any other settings)")
    return SCENARIOS.get(name)
