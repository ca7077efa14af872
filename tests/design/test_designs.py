"""The stored synthesized controllers: what their sidecars claim (the Tustin image of the certified
K, the plant they were designed for, the recorded mu) recomputed, stability, safety in MuJoCo."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from conftest import paper_corner, rebuilt_mu, require_files, shipped
from controllers.lti.executor import LTIController
from controllers.lti.spec import load_lti
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.design.stored import load_analysis, save_design
from testbed.design.torque.designs import TORQUE_DESIGNS
from testbed.design.velocity.designs import DESIGNS, SAFETY_SIGNAL_DESIGNS, prepare, synthesize
from testbed.design.velocity.synthesis import REGIME_DESIGNS
from testbed.runner import simulate

CORNERS = [(0.8, 0.8, 0.8), (1.2, 1.2, 1.2), (0.8, 1.2, 0.8), (1.2, 0.8, 1.2)]


@pytest.fixture(scope="module")
def context():
    return prepare()


#: Frequencies of the Tustin check [rad/s], below the 1 kHz Nyquist frequency (3142 rad/s).
TUSTIN_CHECK_W = np.array([0.1, 1.0, 10.0, 100.0, 1000.0])
#: Relative gap allowed between K_d(e^{j w dt}) and K(j (2 / dt) tan(w dt / 2)): the map is
#: exact, so only rounding remains (measured 1e-13 to 2e-9).
TUSTIN_RTOL = 1e-7
#: Relative agreement of a recomputed mu peak with the recorded one: the record is the same
#: mussv bound on the same grid (measured gap < 1e-15 for these five).
MU_RTOL = 1e-4


@pytest.mark.parametrize("name", DESIGNS)
def test_stored_controller_is_the_tustin_image_of_its_certified_k(name: str, context) -> None:
    """What the sidecar says of the stored K(z), recomputed from the stored files.

    K_d(e^{j w dt}) = K(j (2 / dt) tan(w dt / 2)) exactly for the bilinear map, with K the
    continuous controller of ``NAME.plant.npz`` (the one mu is certified on); the orders agree;
    the plant hash is that of the outer loop identified afresh (``prepare``); the Delta blocks
    are those of the stored plant.
    """
    shipped(f"{name}.npz", f"{name}.json", f"{name}.plant.npz")
    spec = load_lti(SYNTHESIZED_DIR / f"{name}.npz")
    stored = load_analysis(SYNTHESIZED_DIR, name)
    meta = spec.metadata["synthesis"]
    assert spec.dt == pytest.approx(1e-3) and spec.spectral_radius < 1.0
    assert meta["discretization"].startswith("Tustin")
    k_disc = ct.ss(spec.A, spec.B, spec.C, spec.D, spec.dt)
    for w in TUSTIN_CHECK_W:
        kd = k_disc(np.exp(1j * w * spec.dt))
        kc = stored["K"](1j * (2 / spec.dt) * np.tan(w * spec.dt / 2))
        assert np.max(np.abs(kd - kc)) <= TUSTIN_RTOL * np.max(np.abs(kc)), (name, w)
    assert spec.order == stored["K"].nstates == meta["continuous_order"]
    assert spec.metadata["plant_hash"] == context.plant_hash
    assert meta["blk"] == stored["blk"]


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
    """The sidecar's mu peak, recomputed on the whole stored grid from the stored P and K."""
    mu = rebuilt_mu(name)
    meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
    assert mu.peak == pytest.approx(meta["mu_peak"], rel=MU_RTOL), (name, mu.peak_omega)


def _certifies(name: str) -> bool:
    """mu < 1, recomputed, on a Delta with uncertainty blocks (not only performance)."""
    mu = rebuilt_mu(name)
    return mu.peak < 1.0 and len(mu.stored["blk"]) > 1


#: The stored designs with a robust mu certificate (recomputed in the next two tests).
CERTIFIED = ("mu", "dsa_mu", "dsa_mu_task")


def test_the_certified_designs_are_mu_dsa_mu_and_dsa_mu_task() -> None:
    """hinf has only the performance block; dsa_mu_literal's peak is over 1 (4.09).

    Recomputed for every stored design; the sidecars' own claims must say the same.
    """
    assert [name for name in DESIGNS if _certifies(name)] == list(CERTIFIED)
    claimed = []
    for name in DESIGNS:
        meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
        if meta["mu_peak"] < 1.0 and len(meta["blk"]) > 1:
            claimed.append(name)
    assert claimed == list(CERTIFIED)


@pytest.mark.parametrize("name", CERTIFIED)
def test_robust_designs_certify_mu_below_one(name: str) -> None:
    """mu < 1 on the design's own Delta, recomputed: N = F_l(P, K), mussv on the stored grid.

    Nothing is taken from the recorded peak: the closed loop is rebuilt from the stored
    analysis model P and controller K, and its mu upper bound over the stored block structure
    is computed afresh on every frequency of the stored grid (as
    ``scripts/inspect_controller.py``). The recorded gamma of the last K step must bound it:
    any D scaling gives an upper bound of mu, the fitted D(s) of gamma included.
    """
    meta = load_lti(SYNTHESIZED_DIR / f"{name}.npz").metadata["synthesis"]
    mu = rebuilt_mu(name)
    assert mu.evaluated == len(mu.omega)
    assert mu.stored["blk"] == meta["blk"] and len(meta["blk"]) > 1
    assert mu.peak < 1.0, (name, mu.peak, mu.peak_omega)
    assert mu.peak == pytest.approx(meta["mu_peak"], rel=MU_RTOL)
    assert mu.peak <= meta["gamma"] * (1 + 1e-6) and meta["gamma"] < 1.0


def test_every_shipped_design_is_in_the_package() -> None:
    """The stored designs are package data: each regime's, with the model its MPC reads.

    A regime stores every design its manifest does not mark failed (none is, today; the
    failed ones are checked absent in tests/design/test_regime_designs.py).
    """
    import json

    from controllers.mpc.store import ACCELERATION_MODEL_FILE, PREDICTION_MODEL_FILE

    def design(prefix: str, name: str) -> list[str]:
        return [f"{prefix}{name}{suffix}" for suffix in (".npz", ".json", ".plant.npz")]

    names = [PREDICTION_MODEL_FILE] + [f for n in DESIGNS for f in design("", n)]
    for regime, designs, model in (("paper_soft", REGIME_DESIGNS, PREDICTION_MODEL_FILE),
                                   ("paper_fast", REGIME_DESIGNS, PREDICTION_MODEL_FILE),
                                   ("paper_torque", TORQUE_DESIGNS, ACCELERATION_MODEL_FILE)):
        (manifest,) = shipped(f"{regime}/regime.json")
        results = json.loads(manifest.read_text())["designs"]
        assert set(results) == set(designs), regime
        names += [f"{regime}/{model}"] + [
            f for n in designs if "failed" not in results[n] for f in design(f"{regime}/", n)]
    assert len(shipped(*names)) == len(names)


def test_a_missing_shipped_file_fails_and_names_it(tmp_path) -> None:
    """The helper the tests use instead of skipping: it fails, naming what is missing."""
    (tmp_path / "here.npz").write_bytes(b"")
    assert require_files(tmp_path, "here.npz") == [tmp_path / "here.npz"]
    with pytest.raises(pytest.fail.Exception, match=r"missing: .*gone\.npz, .*lost\.json"):
        require_files(tmp_path, "here.npz", "gone.npz", "lost.json")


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


def test_the_robustness_analysis_runs_once_per_stored_files(tmp_path, monkeypatch) -> None:
    """compare and the analysis stage share one computation; a changed file computes again."""
    import os
    import shutil

    from testbed.design import analysis

    for suffix in (".npz", ".json", ".plant.npz"):
        shutil.copy(SYNTHESIZED_DIR / f"mu{suffix}", tmp_path / f"mu{suffix}")
    calls = []
    real = analysis._design_robustness

    def counted(name, directory):
        calls.append(name)
        return real(name, directory)

    monkeypatch.setattr(analysis, "_design_robustness", counted)
    first = analysis.design_robustness("mu", tmp_path)
    first["mu_upper"].clear()  # a caller's edit does not reach the cache
    again = analysis.design_robustness("mu", tmp_path)
    assert calls == ["mu"] and len(again["mu_upper"]) == len(analysis.GRID)
    st = (tmp_path / "mu.plant.npz").stat()
    os.utime(tmp_path / "mu.plant.npz", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert analysis.design_robustness("mu", tmp_path) == again and calls == ["mu", "mu"]
