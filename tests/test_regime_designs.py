"""The designs stored per regime (controllers/synthesized/<regime>/, issue 12 slice 3)."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest

from controllers.lti_spec import load_lti
from controllers.mpc_store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.regime_store import design_regime, regime_names, regimes
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.design.designs import SAFETY_SIGNAL_DESIGNS
from testbed.design.regime_files import REGIME_MANIFEST
from testbed.design.regime_synthesis import REGIME_DESIGNS
from testbed.scenarios.regime import regime_name, regime_scenario

VELOCITY_REGIMES = [r for r in ("paper_soft", "paper_fast") if r in regimes(SYNTHESIZED_DIR)]
STORED = [(r, n) for r in VELOCITY_REGIMES for n in REGIME_DESIGNS
          if (SYNTHESIZED_DIR / r / f"{n}.npz").is_file()]


def test_the_velocity_regimes_are_stored() -> None:
    assert VELOCITY_REGIMES == ["paper_soft", "paper_fast"]
    for regime in VELOCITY_REGIMES:
        manifest = json.loads((SYNTHESIZED_DIR / regime / REGIME_MANIFEST).read_text())
        assert manifest["regime"] == regime
        assert regime_name(regime_scenario(regime)) == regime
        assert set(manifest["designs"]) == set(REGIME_DESIGNS)
        for name, result in manifest["designs"].items():
            assert ("failed" in result) != (SYNTHESIZED_DIR / regime / f"{name}.npz").is_file()
        assert f"{regime}/mu_cbf" in regime_names(SYNTHESIZED_DIR)


@pytest.mark.parametrize(("regime", "name"), STORED)
def test_regime_design_records_its_regime_and_stabilizes_its_plant(regime: str, name: str
                                                                   ) -> None:
    """Discrete closed loop on the regime's identified plant, every frozen activation."""
    spec = load_lti(SYNTHESIZED_DIR / regime / f"{name}.npz")
    assert spec.metadata["regime"] == regime
    assert design_regime(make_controller(f"{regime}/{name}")) == regime
    g = load_prediction_model(SYNTHESIZED_DIR / regime / PREDICTION_MODEL_FILE)
    kd = ct.ss(spec.A, spec.B, spec.C, spec.D, spec.dt)
    bar = spec.metadata["synthesis"]["barrier"]
    thetas = [0.0, 0.5, 1.0] if name in SAFETY_SIGNAL_DESIGNS else [0.0]
    for theta in thetas:
        meas = -np.eye(3)
        if name in SAFETY_SIGNAL_DESIGNS:
            meas = np.vstack([-np.eye(3), -theta * np.outer(bar["direction"], bar["gradient"])])
        loop = ct.feedback(g, kd * ct.ss([], [], [], -meas, spec.dt), sign=-1)
        assert np.max(np.abs(loop.poles())) < 1.0, (regime, name, theta)


def test_the_soft_regime_s_cover_is_sized_by_the_masses() -> None:
    """kv x 0.03: |W_I| at DC is ten times the default regime's 0.070."""
    soft = json.loads((SYNTHESIZED_DIR / "paper_soft" / REGIME_MANIFEST).read_text())
    assert soft["cover"]["magnitude_at"]["0.1"] > 0.5
    default = json.loads((SYNTHESIZED_DIR / "mu.json").read_text())["synthesis"]["cover"]
    assert abs(np.polyval(default["num"], 0.1j) / np.polyval(default["den"], 0.1j)) < 0.08
