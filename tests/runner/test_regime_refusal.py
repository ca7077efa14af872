"""A stored design knows its regime and is refused in another (issue 12, slice 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controllers.lti.spec import LTISpec, load_lti
from controllers.regime_store import LEGACY_REGIME, design_regime
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.cli import main
from testbed.errors import ControllerError
from testbed.runner.regime import check_regimes, in_regime
from testbed.scenarios import SCENARIOS
from testbed.scenarios.regime import DEFAULT_REGIME

DEFAULT_DESIGNS = ("hinf", "mu", "dsa_mu", "dsa_mu_literal", "dsa_mu_task")


def _static_design(tmp_path: Path, regime: str | None) -> Path:
    """A static-gain velocity design (u = qdot_d + 20 e) stored with ``regime`` in its sidecar."""
    meta = {"plant_hash": None, "synthesis": {}} | ({"regime": regime} if regime else {})
    spec = LTISpec(A=np.zeros((0, 0)), B=np.zeros((0, 3)), C=np.zeros((3, 0)),
                   D=20.0 * np.eye(3), dt=0.001, name="k", command_level="velocity",
                   inputs=("tracking_error",), feedforward="reference_velocity", metadata=meta)
    npz, _ = spec.save(tmp_path / f"k_{regime}")
    return npz


def test_the_default_designs_record_the_default_regime() -> None:
    assert LEGACY_REGIME == DEFAULT_REGIME
    for name in DEFAULT_DESIGNS:
        side = json.loads((SYNTHESIZED_DIR / f"{name}.json").read_text())
        assert side["regime"] == DEFAULT_REGIME
        assert design_regime(make_controller(name)) == DEFAULT_REGIME
    for name in ("mpc", "mu_cbf", "mu_proj"):  # they read the default regime's stored files
        assert design_regime(make_controller(name)) == DEFAULT_REGIME
    for name in ("pd", "ctc", "pd_cbf"):  # they read none
        assert design_regime(make_controller(name)) is None


def test_regime_round_trips_through_the_sidecar_and_is_optional(tmp_path: Path) -> None:
    assert load_lti(_static_design(tmp_path, "paper_soft")).metadata["regime"] == "paper_soft"
    legacy = load_lti(_static_design(tmp_path, None))
    assert "regime" not in legacy.metadata
    assert "regime" not in json.loads((tmp_path / "k_None.json").read_text())
    assert design_regime(make_controller(str(tmp_path / "k_None.npz"))) == LEGACY_REGIME


def test_a_design_for_one_regime_is_refused_in_another(tmp_path: Path) -> None:
    soft = make_controller(str(_static_design(tmp_path, "paper_soft")))
    paper, soft_scenario = SCENARIOS.get("paper"), SCENARIOS.get("paper_soft")
    with pytest.raises(ControllerError, match="designed for regime 'paper_soft'.*--force"):
        check_regimes(paper, {"k": soft})
    assert check_regimes(soft_scenario, {"k": soft}) == []
    assert check_regimes(SCENARIOS.get("paper_soft_free"), {"k": soft}) == []  # same regime
    with pytest.raises(ControllerError, match="designed for regime 'paper'"):
        check_regimes(soft_scenario, {"mu": make_controller("mu")})
    notes = check_regimes(soft_scenario, {"mu": make_controller("mu")}, force=True)
    assert len(notes) == 1 and notes[0].startswith("--force")
    assert check_regimes(soft_scenario, {"pd": make_controller("pd")}) == []


def test_velocity_designs_cannot_run_at_the_torque_level_even_forced() -> None:
    with pytest.raises(ControllerError, match="torque level"):
        check_regimes(SCENARIOS.get("paper_torque"), {"pd": make_controller("pd")}, force=True)
    assert check_regimes(SCENARIOS.get("paper_torque"), {"ctc": make_controller("ctc")}) == []


def test_the_command_line_refuses_unless_forced(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = str(_static_design(tmp_path, "paper_soft"))
    assert main(["run", "--scenario", "paper", "--controller", path, "--set", "duration=0.1"]) == 2
    err = capsys.readouterr().err
    assert "designed for regime 'paper_soft'" in err and "--force" in err
    assert main(["run", "--scenario", "paper", "--controller", path, "--set", "duration=0.1",
                 "--force"]) == 0
    assert "--force: controller" in capsys.readouterr().err


def test_bare_names_resolve_to_the_regime_s_own_design_where_stored() -> None:
    paper = SCENARIOS.get("paper")
    assert in_regime("mu", paper) == "mu"
    assert in_regime("pd", SCENARIOS.get("paper_soft")) == "pd"
    assert in_regime("x/mu.npz", SCENARIOS.get("paper_soft")) == "x/mu.npz"
    assert (SYNTHESIZED_DIR / "paper_soft" / "mu.npz").is_file(), "shipped paper_soft/mu missing"
    assert in_regime("mu", SCENARIOS.get("paper_soft_free")) == "paper_soft/mu"
    assert design_regime(make_controller("paper_soft/mu")) == "paper_soft"
    with pytest.raises(ControllerError, match="unknown controller"):
        make_controller("no_such_regime/mu")
