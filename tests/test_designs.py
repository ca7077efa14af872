"""The stored synthesized controllers: stability, recorded mu, and safety in MuJoCo."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from conftest import paper_corner, rebuilt_mu_peak
from controllers.lti import LTIController
from controllers.lti_spec import load_lti
from controllers.registry import SYNTHESIZED_DIR, make_controller
from controllers.robust.freqresp import freqresp_batch
from controllers.robust.mu import mussv
from testbed.design.designs import (
    DESIGNS,
    SAFETY_SIGNAL_DESIGNS,
    load_analysis,
    prepare,
    save_design,
    synthesize,
)
from testbed.runner import simulate

CORNERS = [(0.8, 0.8, 0.8), (1.2, 1.2, 1.2), (0.8, 1.2, 0.8), (1.2, 0.8, 1.2)]


@pytest.fixture(scope="module")
def context():
    return prepare()


@pytest.mark.parametrize("name", DESIGNS)
def test_stored_controller_is_well_formed(name: str) -> None:
    spec = load_lti(SYNTHESIZED_DIR / f"{name}.npz")
    assert spec.dt == pytest.approx(1e-3) and spec.spectral_radius < 1.0
    meta = spec.metadata["synthesis"]
    for key in ("history", "mu_peak", "gamma", "weights", "blk", "discretization"):
        assert key in meta
    assert spec.metadata["plant_hash"].startswith("sha256:")


def _activation_modes(name: str) -> list[float]:
    return [0.0, 0.5, 1.0] if name in SAFETY_SIGNAL_DESIGNS else [0.0]


@pytest.mark.parametrize("name", DESIGNS)
def test_stored_controller_stabilizes_identified_plant(name: str, context) -> None:
    """Discrete closed loop: identified G(z) with the stored K(z), u = K [e; s], e = -q.

    For dsa_mu the safety signal is linear in the active zone, s = -theta n_q g^T q: every
    frozen activation theta in {0, 0.5, 1} must be stable.
    """
    spec = load_lti(SYNTHESIZED_DIR / f"{name}.npz")
    g = context.plant_discrete
    kd = ct.ss(spec.A, spec.B, spec.C, spec.D, spec.dt)
    bar = context.barrier
    for theta in _activation_modes(name):
        meas = -np.eye(3)
        if name in SAFETY_SIGNAL_DESIGNS:
            meas = np.vstack([-np.eye(3), -theta * np.outer(bar.direction, bar.gradient)])
        loop = ct.feedback(g, kd * ct.ss([], [], [], -meas, spec.dt), sign=-1)
        assert np.max(np.abs(loop.poles())) < 1.0, (name, theta)


@pytest.mark.parametrize("name", DESIGNS)
def test_recorded_mu_matches_fresh_mussv(name: str) -> None:
    stored = load_analysis(SYNTHESIZED_DIR, name)
    meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
    resp = freqresp_batch(stored["N"], stored["omega"])
    fresh = mussv(resp, stored["blk"], lower=False).peak
    assert fresh == pytest.approx(meta["mu_peak"], rel=0.02)


def _claims_certificate(name: str) -> bool:
    """The sidecar says mu < 1 on a Delta with uncertainty blocks (not only performance)."""
    meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
    return meta["mu_peak"] < 1.0 and len(meta["blk"]) > 1


#: The stored designs whose synthesis metadata claims a robust mu certificate.
CERTIFIED = [name for name in DESIGNS if _claims_certificate(name)]


def test_the_certified_designs_are_mu_dsa_mu_and_dsa_mu_task() -> None:
    """hinf has only the performance block; dsa_mu_literal's recorded peak is over 1."""
    assert CERTIFIED == ["mu", "dsa_mu", "dsa_mu_task"]


@pytest.mark.parametrize("name", CERTIFIED)
def test_robust_designs_certify_mu_below_one(name: str) -> None:
    """mu < 1 on the design's own Delta, recomputed: N = F_l(P, K), mussv on the stored grid.

    Nothing is taken from the recorded peak: the closed loop is rebuilt from the stored
    analysis model P and controller K, and its mu upper bound over the stored block structure
    is computed afresh on the stored frequency grid (as ``scripts/inspect_controller.py``).
    """
    meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
    peak, stored, _ = rebuilt_mu_peak(name)
    assert stored["blk"] == meta["blk"]
    assert peak < 1.0, (name, peak)
    assert peak == pytest.approx(meta["mu_peak"], rel=0.02) and meta["gamma"] < 1.0


def _corner(name: str, corner: tuple[float, float, float]):
    return simulate(paper_corner(corner), make_controller(name), seed=0).metrics


@pytest.mark.parametrize("corner", CORNERS)
def test_dsa_mu_safe_and_mu_violates_at_mass_corners(corner) -> None:
    dsa = _corner("dsa_mu", corner)
    mu = _corner("mu", corner)
    assert not dsa["diverged"] and not mu["diverged"]
    assert dsa["min_h_m"] >= 0.0
    assert mu["min_h_m"] < 0.0


def test_regenerating_mu_reproduces_the_stored_peak(context, tmp_path) -> None:
    design = synthesize("mu", context, verbose=False)
    save_design(design, tmp_path)
    stored = load_lti(SYNTHESIZED_DIR / "mu.npz").metadata["synthesis"]["mu_peak"]
    assert design.synthesis["mu_peak"] == pytest.approx(stored, rel=0.02)
    assert LTIController(load_lti(tmp_path / "mu.npz")).spec.order == design.spec.order


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hinf", "dsa_mu", "dsa_mu_literal"])
def test_regenerating_reproduces_the_stored_peak(name: str, context) -> None:
    design = synthesize(name, context, verbose=False)
    stored = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]["mu_peak"]
    assert design.synthesis["mu_peak"] == pytest.approx(stored, rel=0.02)
