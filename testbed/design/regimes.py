"""What every regime's synthesis shares: the cover held below its grid, the manifest, one design.

Used by :mod:`testbed.design.velocity.synthesis` (velocity level) and
:mod:`testbed.design.torque.synthesis` (torque level).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.robust.errors import RobustError
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.stored import DesignContext
from testbed.design.uncertainty import COVER_GRID, PlantFamily
from testbed.errors import TestbedError
from testbed.scenarios import Scenario

#: Frequencies below the cover grid where each member's relative error is held at its value
#: at the grid's first point [rad/s] (:func:`hold_below`): down to the D-K grid's 1e-3 rad/s.
LOW_GRID = np.logspace(-3, np.log10(COVER_GRID[0]), 12, endpoint=False)
#: Frequencies at which regime.json reports |W_I| [rad/s].
COVER_REPORT_OMEGA = (0.0, 1e-3, 0.1, 1.0, 10.0, 100.0, 1000.0)
#: The manifest of a regime's folder.
REGIME_MANIFEST = "regime.json"


def hold_below(family: PlantFamily, nominal: ct.StateSpace, low: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The family on ``low`` + its grid, each member's relative error held below the grid.

    A frozen linearization along the moving path is not an LTI plant over periods much longer
    than a lap: below 0.1 rad/s its Coriolis terms make G_i^-1 G_0 drift from 1 (in the default
    regime 0.41 at 1e-3 rad/s, 1.16 with a 2 s lap, 6.0 with kv x 0.03), which no loop acting
    within a lap sees. Left unconstrained there, the order-2 fit of ``paper_fast``'s cover put a
    pole at 1e-3 rad/s (|W_I(0)| = 2.2 against 0.076 on the grid) and mu's peak (1.65) sat on
    it. Below the grid each member is G_0(jw) (I + E_i(j w_0)), E_i(j w_0) = G_0^-1 G_i - I at
    the grid's first frequency w_0: the cover is flat there at its w_0 value.

    Returns
    -------
    (omega, nominal, responses)
        The joined grid [rad/s], G_0 (F, 3, 3) and the members (K, F, 3, 3).

    """
    g0_low = freqresp_batch(nominal, low)
    e0 = np.linalg.solve(family.nominal[0][None], family.responses[:, 0]) - np.eye(3)
    low_resp = np.einsum("fij,kjl->kfil", g0_low, np.eye(3)[None] + e0)
    return (np.concatenate([low, family.omega]), np.concatenate([g0_low, family.nominal]),
            np.concatenate([low_resp, family.responses], axis=1))


def run_design(run: Callable[[], list[Path]], name: str, verbose: bool) -> dict[str, Any]:
    """Run one design's synthesis and saving; its summary, or the error that stopped it."""
    try:
        paths = run()
    except (RobustError, TestbedError) as exc:
        say(verbose, f"{name}: FAILED: {exc}")
        return {"failed": f"{type(exc).__name__}: {exc}"}
    side = json.loads(paths[1].read_text())
    syn = side.get("synthesis", {})
    summary = {"mu_peak": syn.get("mu_peak"), "gamma": syn.get("gamma"),
               "order": syn.get("continuous_order"), "certified": syn.get("certified")}
    say(verbose, f"{name}: mu peak {summary['mu_peak']}, order {summary['order']}")
    return summary


def write_manifest(out: Path, regime: str, scenario: Scenario, results: dict[str, Any],
                   timings: dict[str, float], **extra: Any) -> Path:
    """``regime.json``: the regime, its scenario, each design's result, the timings [s].

    A manifest of the same regime already there keeps the entries of the designs not made now
    (``synthesize --only NAME`` updates its own).
    """
    path = out / REGIME_MANIFEST
    out.mkdir(parents=True, exist_ok=True)
    seconds = {k: round(v, 2) for k, v in timings.items()}
    if path.is_file():
        old = json.loads(path.read_text())
        if old.get("regime") == regime:
            results = {**old.get("designs", {}), **results}
            seconds = {**old.get("seconds", {}), **seconds}
    data = {"regime": regime, "scenario": scenario.to_dict(), "designs": results,
            "seconds": seconds, **extra}
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def cover_summary(ctx: DesignContext, **extra: Any) -> dict[str, Any]:
    """W_I's coefficients and |W_I| at :data:`COVER_REPORT_OMEGA`, for ``regime.json``."""
    w_i = ctx.cover_weight
    return {"num": w_i.num[0][0].tolist(), "den": w_i.den[0][0].tolist(),
            "magnitude_at": {f"{w:g}": float(abs(w_i(1j * w))) for w in COVER_REPORT_OMEGA},
            "held_below_rad_s": float(COVER_GRID[0]), **extra}


def say(verbose: bool, text: str) -> None:
    """Print ``text`` (flushed) when ``verbose``."""
    if verbose:
        print(text, flush=True)
