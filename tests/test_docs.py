"""Doc lines that state behaviour, checked against the code (README.md, docs/)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from controllers.registry import make_controller
from testbed.runner import simulate
from testbed.runner.safety import COLLISION, MARGIN, VIOLATION
from testbed.scenarios.resolve import resolve_scenario

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_the_readme_set_example_shows_an_effect() -> None:
    """The example's own numbers: mu's RMSE on paper_fast without and with the --set."""
    line = next(x for x in README.splitlines() if "--set mass_scale=[1.2,1.2,1.2]" in x)
    before, after = (float(v) for v in re.search(r"RMSE ([\d.]+) -> ([\d.]+) mm", line).groups())
    assert "--scenario paper_fast" in line and "--controllers mu" in line
    rmse = {s: 1e3 * simulate(resolve_scenario("paper_fast", None, s), make_controller(
        "paper_fast/mu"), 0).metrics["rmse_m"] for s in ((), ("mass_scale=[1.2,1.2,1.2]",))}
    assert [round(v, 3) for v in rmse.values()] == [before, after]


def test_the_readme_says_what_mass_scale_alone_does() -> None:
    scenario = resolve_scenario("paper", None, ["mass_scale=[1.2,1.2,1.2]"])
    assert scenario.uncertainty.mode == "fixed"
    assert tuple(scenario.uncertainty.inertia_scale) == (1.0, 1.0, 1.0)
    assert ('`mass_scale` alone also fixes the inertias at 1 and switches `uncertainty.mode` '
            'from "sampled" to "fixed"') in _flat(README)


def test_the_readme_states_one_default_run_count_per_study_kind() -> None:
    from testbed.cli import parser
    from testbed.cli.frontier import POINT_RUNS
    from testbed.study.compare.study import MONTE_CARLO_RUNS
    from testbed.study.frontier.matched.study import TRACKING_RUNS

    violation = parser().parse_args(["violation", "--controllers", "pd"]).runs
    text = _flat(README)
    assert (f"{MONTE_CARLO_RUNS} Monte Carlo runs per controller for the comparison" in text
            and f"{POINT_RUNS} seeds per knob value for a `frontier` point" in text
            and f"{TRACKING_RUNS} tracking runs per design for `matched`" in text
            and f"{violation} runs for `violation`" in text)


def test_the_readme_trajectory_columns_exist() -> None:
    from testbed.runner.trajectory import trajectory_columns

    text = _flat(README)
    named = re.search(r"the unit after the last `_`: (.*?), the controller's diagnostics", text)
    result = simulate(resolve_scenario("paper", None, ["duration=0.01"]),
                      make_controller("pd"), 0)
    columns = trajectory_columns(result)
    for name in re.findall(r"`([a-z0-9_]+)`", named.group(1)):
        assert name in columns, name
    assert 'pd.read_csv("out/dsa_mu.csv")' in README


def test_the_safety_vocabulary_is_defined_once_in_formulation() -> None:
    text = (ROOT / "docs" / "formulation.md").read_text()
    section = text.split("### Safety vocabulary")[1].split("\n## ")[0]
    for word, rule in ((VIOLATION, "h < 0 at the *true* obstacle"),
                       (COLLISION, "contact with the obstacle or clearance c < 0"),
                       (MARGIN, "min h over the run [m]")):
        assert f"- **{word}**: {rule}" in _flat(section), word


@pytest.mark.parametrize("doc", ["your-controller.md", "formulation.md"])
def test_the_docs_quote_the_envs_own_words(doc: str) -> None:
    source = (ROOT / "testbed" / "envs" / "gymnasium.py").read_text()
    assert 'f"{VIOLATION}: h = {h:.4g} m < 0 at t = {t:.3f} s"' in source
    assert "violation: h = " in (ROOT / "docs" / doc).read_text()


def test_the_readme_smoke_run_is_the_quick_options() -> None:
    from testbed.cli import parser
    from testbed.study.reproduce.reproduction import QUICK_DURATION_S, QUICK_MC_RUNS

    text = _flat(README)
    assert (f"({QUICK_DURATION_S:g} s runs, at most {QUICK_MC_RUNS} Monte Carlo runs per "
            "controller, a smoke-size matched study)") in text
    command = re.search(r"`python -m testbed (reproduce --quick --out out/quick)`", text)
    args = parser().parse_args(command.group(1).split())
    assert args.quick and str(args.out) == "out/quick"
