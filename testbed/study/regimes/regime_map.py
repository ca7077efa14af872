"""Regimes in the study: each regime's stored certificates, and the sweep with its regime map.

:func:`rs_peaks` recomputes, from a regime's stored ``NAME.plant.npz``, the robust-stability mu
peak of each design against the mass/inertia uncertainty on that regime's classical-mu model
(:func:`testbed.design.analysis.common_robustness`, Delta_p block). :func:`regime_study` runs
the degradation sweep over regimes (:mod:`testbed.study.regimes.sweep`), judges the regime map
(:mod:`testbed.study.ledger.regimes`) and writes both.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from controllers.regime_store import regime_dir
from controllers.registry import SYNTHESIZED_DIR
from testbed.design.analysis import common_robustness
from testbed.design.stored import analysis_file
from testbed.study.ledger.regimes import RS_DESIGNS, regime_map, render_regime_map
from testbed.study.regimes.files import write_sweep
from testbed.study.regimes.sweep import SWEEP_CONTROLLERS, regime_points, run_sweep


def rs_peaks(regime: str, names: Sequence[str] = RS_DESIGNS) -> dict[str, float]:
    """{design: RS mu peak [-] on ``regime``'s classical-mu model}, for the designs stored."""
    directory = regime_dir(SYNTHESIZED_DIR, regime)
    if not analysis_file(directory, "mu").is_file():
        return {}
    return {n: common_robustness(n, directory)["common_rs_mu_peak"] for n in names
            if analysis_file(directory, n).is_file()}


def regime_study(regimes: Sequence[str], out: str | Path,
                 controllers: Sequence[str] = SWEEP_CONTROLLERS, *, interior: int = 8,
                 seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """The sweep over ``regimes``, their RS peaks and the regime map, written under ``out``.

    Writes ``sweep.json``, ``sweep.md``, the figures and ``regime_map.md``; returns the sweep
    result with ``regime_map`` (the entries) and ``rs_peaks`` added.
    """
    result = run_sweep(regime_points(regimes), controllers, interior=interior, seed=seed,
                       progress=progress)
    rs = {r: rs_peaks(r) for r in regimes}
    entries = regime_map(result, regimes, rs)
    result.update(rs_peaks=rs, regime_map=entries)
    write_sweep(result, out)
    (Path(out) / "regime_map.md").write_text("# Regime map\n\n" + render_regime_map(entries))
    return result
