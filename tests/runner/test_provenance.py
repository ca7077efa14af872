"""Every record names what made it: controller, knob, regime, robot, code version and seed."""

from __future__ import annotations

import re
from pathlib import Path

from conftest import shortened
from controllers.registry import make_controller
from testbed.campaign.executors import LocalExecutor
from testbed.campaign.pins import code_pin
from testbed.campaign.run import CampaignSpec, read_results, run_campaign
from testbed.runner import run_batch, simulate
from testbed.runner.provenance import ROBOT, code_version, label

SCENARIO = shortened("paper", 0.05)
KEYS = ("knob", "knob_m", "label", "regime", "design_regime", "robot", "code_version")


def test_a_run_names_its_knob_regime_robot_and_code() -> None:
    m = simulate(SCENARIO, make_controller("mu_cbf@0.015"), seed=4).metrics
    assert (m["controller"], m["knob"], m["knob_m"], m["label"]) == (
        "mu_cbf", "d_m", 0.015, "mu_cbf@0.015")
    assert (m["regime"], m["design_regime"], m["robot"], m["seed"]) == ("paper", "paper",
                                                                        ROBOT, 4)
    assert re.fullmatch(rf"{re.escape(code_pin()['version'])}\+[0-9a-f]{{12}}", m["code_version"])
    code_version.cache_clear()  # the hash of the sources as they are now: the pins' own
    assert code_version() == f"{code_pin()['version']}+{code_pin()['source_sha256'][:12]}"
    plain = simulate(SCENARIO, make_controller("pd"), seed=0).metrics
    assert (plain["knob"], plain["knob_m"], plain["label"], plain["design_regime"]) == (
        None, None, "pd", None)


def test_a_batch_names_the_same_as_its_single_runs() -> None:
    single = simulate(SCENARIO, make_controller("dsa_mu@0.025"), seed=1).metrics
    batch = run_batch(SCENARIO, make_controller("dsa_mu@0.025"), [0, 1])[1].metrics
    assert {k: batch[k] for k in KEYS} == {k: single[k] for k in KEYS}
    assert batch["label"] == "dsa_mu@0.025" and batch["knob"] == "h_act"


def test_labels_show_name_at_knob() -> None:
    assert label("mu_cbf", 0.02) == "mu_cbf@0.02"
    assert label("mu_cbf@0.015", 0.015) == "mu_cbf@0.015"  # asked for as NAME@M: as it is
    assert label("mu", None) == "mu"


def test_campaign_rows_carry_the_provenance(tmp_path: Path) -> None:
    spec = CampaignSpec(SCENARIO, ("pd", "mu_cbf@0.015", "nope.npz"), 2, seed=3, chunk_size=2)
    run_campaign(tmp_path / "mc", spec, executor=LocalExecutor(1), progress=False,
                 warn=lambda _m: None)
    rows = {(r["controller"], r["run"]): r for r in read_results(tmp_path / "mc").to_pylist()}
    knobbed = rows[("mu_cbf@0.015", 1)]
    assert (knobbed["label"], knobbed["knob"], knobbed["knob_m"]) == ("mu_cbf@0.015", "d_m",
                                                                      0.015)
    for row in rows.values():
        assert row["robot"] == ROBOT and re.fullmatch(r"[^+]+\+[0-9a-f]{12}", row["code_version"])
        assert row["regime"] == "paper" and row["seed"] is not None
    failed = rows[("nope.npz", 0)]  # a run that raised still names what it was
    assert failed["failure"] and failed["label"] == "nope.npz" and failed["knob"] is None
    assert rows[("pd", 0)]["label"] == "pd" and rows[("pd", 0)]["knob_m"] is None
