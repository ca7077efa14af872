"""Every ``--set`` key acts or is refused; a scenario file holds finite numbers only."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from testbed.cli import main
from testbed.errors import ScenarioError
from testbed.scenarios import SCENARIOS
from testbed.scenarios.resolve import resolve_scenario

#: (base, --set items, the setting the refusal names as the one that would use the key).
IGNORED = [
    ("paper", ["uncertainty.mass_scale=[1e6,1e6,1e6]"], "uncertainty.mode = 'fixed'"),
    ("paper", ["uncertainty.inertia_scale=[2,2,2]"], "uncertainty.mode = 'fixed'"),
    ("nominal", ["uncertainty.mass_scale=[1.2,1.2,1.2]"], "uncertainty.mode = 'fixed'"),
    ("nominal", ["uncertainty.spread=0.3"], "uncertainty.mode = 'sampled'"),
    ("paper", ["mass_scale=[1.1,1,1]", "uncertainty.spread=0.1"], "uncertainty.mode = 'sampled'"),
    ("paper", ["mass_scale=[1.1,1,1]", "uncertainty.mode=sampled"], "uncertainty.mode = 'fixed'"),
    ("nominal", ["disturbance.amplitude=[9,9,9]"], "disturbance.enabled = true"),
    ("nominal", ["disturbance.start_s=1"], "disturbance.enabled = true"),
    ("paper", ["disturbance.enabled=false", "disturbance.phase=[0,0,0]"],
     "disturbance.enabled = true"),
    ("paper", ["obstacle.position=[1.0,0.2]", "obstacle.intrusion_m=0.05"],
     "obstacle.position = unset"),
    ("paper", ["obstacle.position=[1.0,0.2]", "obstacle.angle=0.5"], "obstacle.position = unset"),
]


@pytest.mark.parametrize("base, sets, used", IGNORED, ids=[" ".join(s) for _, s, _ in IGNORED])
def test_a_key_the_scenario_ignores_is_refused_naming_what_would_use_it(base, sets,
                                                                        used) -> None:
    with pytest.raises(ScenarioError, match="has no effect") as err:
        resolve_scenario(base, None, sets)
    message = str(err.value)
    assert used in message and "\n" not in message


@pytest.mark.parametrize("base, sets, check", [
    ("paper", ["mass_scale=[1.1,1,1]"], lambda s: s.uncertainty.mass_scale == (1.1, 1, 1)),
    ("paper", ["uncertainty.mode=fixed", "uncertainty.mass_scale=[1.1,1,1]"],
     lambda s: s.uncertainty.mode == "fixed" and s.uncertainty.mass_scale[0] == 1.1),
    ("paper", ["uncertainty.spread=0.3"], lambda s: s.uncertainty.spread == 0.3),
    ("nominal", ["disturbance.enabled=true", "disturbance.amplitude=[1,1,1]"],
     lambda s: s.disturbance.amplitude == (1, 1, 1)),
    ("paper", ["obstacle.intrusion_m=0.02"], lambda s: s.obstacle.intrusion_m == 0.02),
])
def test_keys_that_act_still_work(base, sets, check) -> None:
    assert check(resolve_scenario(base, None, sets))


def test_the_cli_refuses_the_ignored_mass_scale_in_one_line(capsys) -> None:
    status = main(["run", "--scenario", "paper", "--set", "uncertainty.mass_scale=[1e6,1e6,1e6]",
                   "--controller", "pd"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.count("\n") == 0 and "sampled" in err and "fixed" in err


def test_a_whole_scenario_file_may_hold_idle_fields(tmp_path: Path) -> None:
    """The falsifier's worst.toml writes every field: a file is not held to the --set rule."""
    path = tmp_path / "s.toml"
    path.write_text('base = "paper"\nmass_scale = [1.1, 1.0, 1.0]\n[uncertainty]\nspread = 0.2\n')
    assert resolve_scenario(None, path).uncertainty.mode == "fixed"


@pytest.mark.parametrize("text", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_a_json_scenario_with_a_non_finite_number_is_refused(tmp_path: Path, text) -> None:
    data = json.dumps(SCENARIOS.get("paper").to_dict()).replace(
        '"settle_band_m": 0.003', f'"settle_band_m": {text}')
    assert text in data
    path = tmp_path / "s.json"
    path.write_text(data)
    with pytest.raises(ScenarioError, match="finite numbers only"):
        resolve_scenario(str(path))
