"""Shared fixtures: short scenarios keep the default suite fast."""

from __future__ import annotations

import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from testbed.scenarios import SCENARIOS, Scenario, Uncertainty  # noqa: E402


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
    """A campaign's stored rows without the wall-clock metrics (for equality checks)."""
    from testbed.campaign import read_results

    return [{k: v for k, v in r.items() if k not in CPU_KEYS}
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


def rebuilt_mu_peak(name: str) -> tuple[float, dict, object]:
    """mu upper-bound peak of a stored design, recomputed: N = F_l(P, K), mussv on the grid.

    Nothing is taken from the recorded peak; the rebuilt N is first checked against the stored
    one. Returns the peak, the stored analysis model (``load_analysis``) and the grid [rad/s].
    """
    import numpy as np

    from controllers.registry import SYNTHESIZED_DIR
    from controllers.robust.freqresp import freqresp_batch
    from controllers.robust.lft import lft_lower
    from controllers.robust.mu import mussv
    from testbed.design.designs import load_analysis

    stored = load_analysis(SYNTHESIZED_DIR, name)
    omega = np.asarray(stored["omega"], dtype=float)
    resp = freqresp_batch(lft_lower(stored["P"], stored["K"]), omega)
    stored_resp = freqresp_batch(stored["N"], omega)
    assert np.max(np.abs(resp - stored_resp)) <= 1e-6 * np.max(np.abs(stored_resp))
    return float(mussv(resp, stored["blk"], omega=omega, lower=False).peak), stored, omega
