"""Shared fixtures: short scenarios keep the default suite fast."""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from testbed.scenarios import SCENARIOS, Scenario, Uncertainty  # noqa: E402


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "shipped(*names): the test needs these files of controllers/synthesized/ "
        "(package data); it fails, naming the missing ones, instead of skipping")


def require_files(root: Path, *names: str) -> list[Path]:
    """``root / name`` for each name, asserted to exist: a missing one fails the calling test.

    For data that is part of the package or of the repository (the stored designs, the
    committed reference report): its absence is a broken checkout or wheel, never a reason to
    skip. The message names every missing file.
    """
    paths = [root / name for name in names]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.fail(f"shipped file(s) missing: {', '.join(missing)}; they are part of the "
                    "package (restore them from git, or regenerate with `python -m testbed "
                    "synthesize`)", pytrace=False)
    return paths


def shipped(*names: str) -> list[Path]:
    """The stored designs ``names`` (paths under ``controllers/synthesized/``), asserted present."""
    from controllers.registry import SYNTHESIZED_DIR

    return require_files(SYNTHESIZED_DIR, *names)


@pytest.fixture(autouse=True)
def _shipped_files(request: pytest.FixtureRequest) -> None:
    """Fail a test marked ``@pytest.mark.shipped(...)`` whose files are missing."""
    for mark in request.node.iter_markers("shipped"):
        shipped(*mark.args)


def shortened(name: str, duration_s: float) -> Scenario:
    """A registered scenario cut to ``duration_s`` (settle window moved inside it)."""
    scenario = SCENARIOS.get(name)
    return dataclasses.replace(
        scenario, duration_s=duration_s, settle_window_s=(0.0, duration_s)
    )


def paper_corner(
    mass: tuple[float, float, float], inertia: tuple[float, float, float] | None = None,
    duration_s: float | None = None,
) -> Scenario:
    """`paper` with fixed link mass (and inertia, default the same) factors, optionally cut."""
    scenario = shortened("paper", duration_s) if duration_s else SCENARIOS.get("paper")
    return dataclasses.replace(
        scenario,
        uncertainty=Uncertainty(mode="fixed", mass_scale=mass, inertia_scale=inertia or mass),
    )


@pytest.fixture
def short_nominal() -> Scenario:
    return shortened("nominal", 1.0)


#: Wall-clock metrics: they differ between two runs of the same seed.
CPU_KEYS = frozenset({"cpu_ms_mean", "cpu_ms_p95", "cpu_ms_max"})


def campaign_rows(out) -> list[dict]:
    """A campaign's stored rows without the wall-clock metrics (for equality checks).

    ``code_version`` goes too: it is the sources' hash as each process first read them, so two
    processes differ in it while the tree is edited (tests/runner/test_provenance.py checks it).
    """
    from testbed.campaign import read_results

    return [{k: v for k, v in r.items() if k not in CPU_KEYS | {"code_version"}}
            for r in read_results(out).to_pylist()]


def mc_row(rmse: float | None, **kw) -> dict:
    """One completed Monte Carlo row (the keys ``mc_stats`` reads), with ``kw`` replaced."""
    row = {"rmse_m": rmse, "min_clearance_m": 0.06, "min_h_m": 0.01, "collision": False,
           "safety_violation": False, "diverged": False, "failure": None, "tv_u": 1.0,
           "cpu_ms_mean": 0.01}
    row.update(kw)
    return row


def kkt_residual(u, u_nom, a, b: float, lo, hi) -> float:
    """Independent optimality check of a projection onto {a . u >= b} within [lo, hi]:
    u = clip(u_nom + lam a) with lam >= 0 complementary; returns the stationarity residual.
    """
    import numpy as np

    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    assert a @ u >= b - 1e-9
    free = (u > lo + 1e-9) & (u < hi - 1e-9) & (a != 0)
    lam = float(np.mean((u - u_nom)[free] / a[free])) if free.any() else 0.0
    assert lam >= -1e-9
    if lam > 1e-9:
        assert a @ u == pytest.approx(b, abs=1e-9)
    return float(np.max(np.abs(u - np.clip(u_nom + lam * a, lo, hi))))


@dataclasses.dataclass(frozen=True)
class RebuiltMu:
    """mu of a stored design's closed loop, rebuilt from its stored plant and controller."""

    #: upper-bound peak over the frequencies evaluated, and where it is [rad/s]
    peak: float
    peak_omega: float
    #: the stored analysis model (``load_analysis``: P, K, N, omega, blk, nmeas, ncon)
    stored: dict[str, Any]
    #: the stored frequency grid [rad/s]
    omega: Any
    #: how many of its frequencies were evaluated
    evaluated: int


#: Relative agreement asked of the rebuilt N = F_l(P, K) with the stored N on the grid.
LFT_RTOL = 1e-6


@functools.cache
def rebuilt_mu(name: str, every: int = 1) -> RebuiltMu:
    """mu upper bound of a stored design, recomputed: N = F_l(P, K), mussv on the stored grid.

    ``name`` is ``NAME`` or ``REGIME/NAME`` under ``controllers/synthesized/``. Nothing is taken
    from the sidecar's recorded peak: the closed loop is rebuilt from the stored generalized
    plant P and continuous controller K (``NAME.plant.npz``), checked against the stored N
    (relative ``LFT_RTOL``), and its mu upper bound over the stored block structure is computed
    on the stored grid, the grid the recorded peak is a maximum over.

    ``every = 1`` evaluates every grid frequency: what a certificate (peak < 1) needs. With
    ``every = k > 1`` only every k-th one, then all of them between the coarse peak's two
    neighbours: the grid peak unless a narrower one sits between two coarse points, about 4x
    cheaper at k = 7 (35 of 140 frequencies). Such a peak makes the result smaller than the
    recorded one, so a comparison with the record fails rather than passes. Cached per
    session: the dsa_mu designs cost 3-8 s each on the whole grid.
    """
    import numpy as np

    from controllers.registry import SYNTHESIZED_DIR
    from controllers.robust.mu.mussv import mussv
    from controllers.robust.statespace.freqresp import freqresp_batch
    from controllers.robust.structure.lft import lft_lower
    from testbed.design.stored import load_analysis

    shipped(f"{name}.npz", f"{name}.json", f"{name}.plant.npz")
    stored = load_analysis(SYNTHESIZED_DIR, name)
    omega = np.asarray(stored["omega"], dtype=float)
    resp = freqresp_batch(lft_lower(stored["P"], stored["K"]), omega)
    stored_resp = freqresp_batch(stored["N"], omega)
    gap = np.max(np.abs(resp - stored_resp)) / np.max(np.abs(stored_resp))
    assert gap <= LFT_RTOL, f"{name}: F_l(P, K) differs from the stored N by {gap:.2e}"

    def upper(idx: Any) -> Any:
        return np.asarray(mussv(resp[idx], stored["blk"], lower=False).upper, dtype=float)

    coarse = np.arange(0, len(omega), every)
    mu = upper(coarse)
    idx = coarse
    if every > 1:
        top = int(coarse[int(np.argmax(mu))])
        fine = np.setdiff1d(np.arange(max(top - every + 1, 0), min(top + every, len(omega))),
                            coarse)
        idx, mu = np.concatenate([coarse, fine]), np.concatenate([mu, upper(fine)])
    k = int(np.argmax(mu))
    return RebuiltMu(peak=float(mu[k]), peak_omega=float(omega[idx[k]]), stored=stored,
                     omega=omega, evaluated=len(idx))


def rebuilt_mu_peak(name: str) -> tuple[float, dict, object]:
    """:func:`rebuilt_mu` on the whole grid as (peak, stored analysis model, grid [rad/s])."""
    mu = rebuilt_mu(name)
    return mu.peak, mu.stored, mu.omega
