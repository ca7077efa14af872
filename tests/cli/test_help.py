"""A command line that teaches itself: examples, defaults, one spelling, words explained."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from controllers.knobs import knob_name, margin_of
from controllers.registry import controller_names, make_controller
from testbed.campaign.summary import SUCCESS_NOTE, format_summary
from testbed.cli import main, parser
from testbed.cli.frontier import swept
from testbed.study.compare.study import MONTE_CARLO_RUNS
from testbed.study.fmt import duration, eta
from testbed.study.regimes.sweep import FOREIGN_NOTE, _progress
from testbed.study.reproduce.reproduction import ReproduceConfig

SHORT = ["--scenario", "paper", "--set", "duration=0.05"]


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_subcommand_ends_its_help_with_examples_of_itself(name: str) -> None:
    text = _commands()[name].format_help()
    examples = text.split("examples:\n")[1]
    assert f"  python -m testbed {name}" in examples


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_default_is_stated_in_help(name: str) -> None:
    command = _commands()[name]
    formatter = command.formatter_class(prog=name)
    for action in command._actions:
        if (not action.option_strings or action.default in (None, False, [])
                or action.default == argparse.SUPPRESS or action.help == argparse.SUPPRESS):
            continue
        text = formatter._get_help_string(action) or ""  # type: ignore[attr-defined]
        assert "default" in text, (name, action.dest, text)


def test_montecarlo_states_what_runs_and_controllers_default_to() -> None:
    text = " ".join(_commands()["montecarlo"].format_help().split())
    assert f"default {MONTE_CARLO_RUNS} for a new campaign" in text
    assert "default for a new campaign: the comparison's" in text


def test_one_spelling_with_the_old_one_kept_as_an_alias() -> None:
    for name in ("run", "compare", "montecarlo", "frontier", "matched", "falsify", "violation"):
        options = {s for a in _commands()[name]._actions for s in a.option_strings}
        assert "--controllers" in options, name
    for spelling in ("--controller", "--controllers"):
        args = parser().parse_args(["run", "--scenario", "paper", spelling, "pd"])
        assert args.controllers == "pd"
        args = parser().parse_args(["falsify", spelling, "pd", "--budget", "3"])
        assert args.controller == "pd"


def test_one_default_run_count_for_the_comparison() -> None:
    """compare, reproduce and a new montecarlo campaign share MONTE_CARLO_RUNS."""
    compare = parser().parse_args(["compare"])
    reproduce = parser().parse_args(["reproduce"])
    assert compare.runs == reproduce.runs == ReproduceConfig(out=Path("x")).runs
    assert compare.runs == MONTE_CARLO_RUNS


def test_a_new_campaign_takes_the_default_runs_and_controllers(tmp_path: Path) -> None:
    from testbed.cli.campaign import _spec
    from testbed.study.compare.study import STUDY_CONTROLLERS

    args = parser().parse_args(["montecarlo", "--out", str(tmp_path / "mc"), *SHORT])
    spec = _spec(args)
    assert spec.runs == MONTE_CARLO_RUNS and spec.controllers == STUDY_CONTROLLERS


def test_list_says_what_each_controller_is_and_its_knob(capsys) -> None:
    assert main(["list"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()
             if line.startswith("  ")}
    for name in controller_names():
        line = lines[name]
        controller = make_controller(name)
        knob = knob_name(controller)
        want = "no knob" if knob is None else (
            f"knob {knob} [m], default {margin_of(controller):g}")
        assert line.rstrip().endswith(want), line
        assert len(line.split(";")[0].split(maxsplit=1)[1]) > 20, line  # a description


def test_frontier_grid_sweeps_only_the_controllers_it_names() -> None:
    names = ["dsa_mu", "mu_cbf", "mpc"]
    assert swept(names, {"mu_cbf": (0.015,)}, asked=False) == ["mu_cbf"]
    assert swept(names, {"mu_cbf": (0.015,)}, asked=True) == names  # --controllers asked
    assert swept(names, {"d_m": (0.01,)}, asked=False) == names  # a knob grid names none
    assert swept(names, {}, asked=False) == names


def test_foreign_is_explained_at_its_first_line_and_in_help(capsys) -> None:
    row = {"rmse_nominal_m": 1e-3, "worst_corner_pct": 1.0, "mean_pct": 0.5, "foreign": True}
    _progress("paper_fast", "dsa_mu", row, explained=False)
    _progress("paper_fast", "mu", row, explained=True)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == FOREIGN_NOTE and out[1].endswith("(foreign)") and len(out) == 3
    assert "(foreign):" in " ".join(_commands()["sweep"].format_help().split())


def test_success_is_explained_where_summarize_prints_it() -> None:
    stats = dict.fromkeys(("failed", "diverged", "collisions", "safety_violations",
                           "successes", "missing"), 0) | {"rows": 2}
    text = format_summary({"scenario": "paper", "runs": 2, "controllers": {"pd": stats}})
    assert "success" in text.splitlines()[1] and SUCCESS_NOTE in text
    assert "violation" in SUCCESS_NOTE and "collision" in SUCCESS_NOTE


def test_long_stages_say_the_overall_time_left() -> None:
    assert eta(3, 12, 90.0) == "point 3 of 12, 1 min 30 s so far, ETA 4 min 30 s"
    assert eta(12, 12, 7300.0) == "point 12 of 12, 2 h 01 min so far"
    assert eta(0, 5, 0.0, "designs done:") == "designs done: 0 of 5, 0 s so far"
    assert duration(59.4) == "59 s"


def test_run_labels_each_record_name_at_knob(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    assert main(["run", *SHORT, "--controllers", "mu_cbf@0.015,mu_cbf@0.02,pd",
                 "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "mu_cbf@0.015" in table and "mu_cbf@0.02" in table
    for folder, knob in (("mu_cbf@0.015", 0.015), ("mu_cbf@0.02", 0.02), ("pd", None)):
        record = json.loads((out / folder / "metrics.json").read_text())
        assert record["knob_m"] == knob and record["seed"] == 0
        assert record["label"] == (folder if knob else "pd")
        assert record["knob"] == ("d_m" if knob else None)
        assert record["regime"] == "paper" and record["robot"] == "arm3"
        assert re.fullmatch(r"[^+]+\+[0-9a-f]{12}", record["code_version"])


def test_a_stored_design_of_another_regime_is_told_the_fix_that_works(capsys) -> None:
    assert main(["run", *SHORT, "--controllers", "paper_soft/mu"]) == 2
    err = capsys.readouterr().err
    assert "pass --controllers mu" in err and "synthesize" not in err
    assert main(["run", *SHORT, "--controllers", "mu"]) == 0  # the fix it names works


def test_a_stage_of_designs_counts_down() -> None:
    from testbed.study.fmt import countdown

    lines: list[str] = []
    started = countdown(3, lines.append)
    for name in ("dsa_mu", "mu_cbf", "mpc"):
        started(name)
    assert lines[0] == "matching dsa_mu (designs done: 0 of 3, 0 s so far)"
    assert lines[2].startswith("matching mpc (designs done: 2 of 3, ") and "ETA" in lines[2]
