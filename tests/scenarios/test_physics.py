"""The physics step as a scenario field: validated, applied to the compiled scene, seeded alike."""

from __future__ import annotations

import dataclasses

import pytest

from testbed.errors import ScenarioError
from testbed.runner.plant import compile_scene
from testbed.scenarios import SCENARIOS, Physics, Scenario, resolve_scenario


@pytest.mark.parametrize(("substeps", "timestep"), [(1, 1e-3), (2, 5e-4), (4, 2.5e-4)])
def test_the_substeps_set_the_compiled_timestep(substeps: int, timestep: float) -> None:
    scenario = dataclasses.replace(SCENARIOS.get("paper"), physics=Physics(substeps))
    assert compile_scene(scenario).opt.timestep == pytest.approx(timestep, rel=1e-12)
    assert scenario.physics.timestep_s == pytest.approx(timestep, rel=1e-12)


def test_the_default_is_two_half_millisecond_steps_and_set_reaches_it() -> None:
    assert SCENARIOS.get("paper").physics == Physics(2)
    assert resolve_scenario("paper", sets=["physics.substeps=1"]).physics == Physics(1)
    # what a TOML or JSON writer makes of it round-trips
    data = SCENARIOS.get("paper").to_dict()
    data["physics"]["substeps"] = 2.0
    assert Scenario.from_dict(data).physics.substeps == 2


@pytest.mark.parametrize("bad", [0, 51, 1.5, True, "2", None, float("nan")])
def test_a_bad_step_count_is_refused_with_what_was_expected(bad: object) -> None:
    with pytest.raises(ScenarioError, match=r"physics.substeps must be a whole number in \[1,"):
        Physics(bad)  # type: ignore[arg-type]
