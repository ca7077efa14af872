"""The designs stored per regime (controllers/synthesized/<regime>/, issue 12 slice 3)."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest

from conftest import rebuilt_mu, shipped
from controllers.lti.spec import load_lti
from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.regime_store import design_regime, regime_names, regimes
from controllers.registry import SYNTHESIZED_DIR, make_controller
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.regimes import REGIME_MANIFEST
from testbed.design.stored import load_analysis
from testbed.design.velocity.designs import SAFETY_SIGNAL_DESIGNS, prepare
from testbed.design.velocity.synthesis import REGIME_DESIGNS, prepare_regime
from testbed.scenarios.regime import regime_name, regime_scenario

#: The velocity-level regimes whose designs are shipped (package data).
VELOCITY_REGIMES = ["paper_soft", "paper_fast"]


def _failed(regime: str) -> set[str]:
    """The designs ``regime``'s manifest records as failed (none without a manifest: then the
    tests below fail on the missing files, naming them)."""
    path = SYNTHESIZED_DIR / regime / REGIME_MANIFEST
    designs = json.loads(path.read_text())["designs"] if path.is_file() else {}
    return {name for name, result in designs.items() if "failed" in result}


#: Every design a regime stores: what its manifest does not mark failed (not what is on disk,
#: so a missing file fails its tests instead of dropping them).
STORED = [(r, n) for r in VELOCITY_REGIMES for n in REGIME_DESIGNS if n not in _failed(r)]


def test_the_velocity_regimes_are_stored() -> None:
    assert [r for r in VELOCITY_REGIMES if r in regimes(SYNTHESIZED_DIR)] == VELOCITY_REGIMES
    for regime in VELOCITY_REGIMES:
        (path,) = shipped(f"{regime}/{REGIME_MANIFEST}")
        manifest = json.loads(path.read_text())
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
    shipped(f"{regime}/{name}.npz", f"{regime}/{name}.json", f"{regime}/{PREDICTION_MODEL_FILE}")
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


#: Coarse-grid step of the recomputed regime peaks (:func:`conftest.rebuilt_mu`): every 7th
#: stored frequency, then every one around the coarse peak (32-41 of 140-300; 6 s for the 8
#: designs against 17 s on the whole grid, the same peaks to 1e-7 as measured).
COARSE_EVERY = 7
#: Relative agreement of a recomputed peak with the recorded one: the record is the same
#: mussv bound on the same grid (measured gap <= 1e-7, the coarse grid's included).
MU_RTOL = 1e-4


@pytest.mark.parametrize(("regime", "name"), STORED)
def test_regime_design_s_recorded_mu_is_recomputed_from_its_stored_plant(regime: str, name: str
                                                                        ) -> None:
    """N = F_l(P, K) from ``NAME.plant.npz``, mussv on the stored grid: the recorded peak.

    Both records are checked against the recomputed peak: the sidecar's ``mu_peak`` and the
    regime manifest's. Whether it is below 1 is the design's own business here (the soft
    regime's dsa_mu and dsa_mu_task are stored above 1, docs/regimes.md).
    """
    mu = rebuilt_mu(f"{regime}/{name}", every=COARSE_EVERY)
    recorded = load_lti(SYNTHESIZED_DIR / regime / f"{name}.npz").metadata["synthesis"]
    manifest = json.loads((SYNTHESIZED_DIR / regime / REGIME_MANIFEST).read_text())
    assert mu.stored["blk"] == recorded["blk"], (regime, name)
    assert mu.peak == pytest.approx(recorded["mu_peak"], rel=MU_RTOL), (mu.peak, mu.peak_omega)
    assert mu.peak == pytest.approx(manifest["designs"][name]["mu_peak"], rel=MU_RTOL)


#: Frequencies of the cover check [rad/s]: DC-like, the mid band, the servo band.
COVER_CHECK_W = np.array([0.1, 10.0, 1000.0])
#: Relative agreement of the cover fitted afresh with the stored one (measured 5e-8).
COVER_RTOL = 1e-5


def _input_cover(name: str) -> np.ndarray:
    """|W_I(j w)| at ``COVER_CHECK_W`` read off the stored plant P of design ``name``.

    P's block from the controls u (its last ``ncon`` inputs) to the uncertainty outputs z_d
    (its first three) is W_I I (testbed/design/plants.py, ``tracking_blocks``); it is checked
    to be that diagonal before its gain is returned.
    """
    shipped(f"{name}.plant.npz")
    stored = load_analysis(SYNTHESIZED_DIR, name)
    block = freqresp_batch(stored["P"], COVER_CHECK_W)[:, :3, -stored["ncon"]:]
    gain = block[:, 0, 0]
    np.testing.assert_allclose(block, gain[:, None, None] * np.eye(3), rtol=0, atol=1e-9)
    return np.abs(gain)


def test_the_soft_regime_s_cover_is_sized_by_the_masses() -> None:
    """kv x 0.03: |W_I| at DC is ten times the default regime's 0.070.

    Recomputed, not read: each regime's +-20 % family is linearized and covered afresh
    (``prepare_regime``, ``prepare``: 2-4 s each), and the designs were made with that cover:
    the W_I inside their stored plant P is the fresh one, and so is the manifest's record.
    """
    soft = prepare_regime(regime_scenario("paper_soft")).cover_weight
    default = prepare().cover_weight
    fresh = {r: np.abs(freqresp_batch(ct.ss(w), COVER_CHECK_W)[:, 0, 0])
             for r, w in (("paper_soft", soft), ("paper", default))}
    assert fresh["paper_soft"][0] > 0.5 and fresh["paper"][0] < 0.08
    assert fresh["paper_soft"][0] / fresh["paper"][0] > 8.0
    for name in ("mu", "dsa_mu"):
        np.testing.assert_allclose(_input_cover(f"paper_soft/{name}"), fresh["paper_soft"],
                                   rtol=COVER_RTOL)
        np.testing.assert_allclose(_input_cover(name), fresh["paper"], rtol=COVER_RTOL)
    manifest = json.loads((SYNTHESIZED_DIR / "paper_soft" / REGIME_MANIFEST).read_text())
    recorded = [manifest["cover"]["magnitude_at"][f"{w:g}"] for w in COVER_CHECK_W]
    np.testing.assert_allclose(recorded, fresh["paper_soft"], rtol=COVER_RTOL)
