"""Monte Carlo histograms: per-run RMSE and min clearance of each controller."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from testbed.errors import FigureError
from testbed.study.figures.common import DPI, MM, FigureFiles, save


def _rows(rows: Any) -> list[Mapping[str, Any]]:
    if hasattr(rows, "to_dict"):  # a pandas DataFrame
        rows = rows.to_dict("records")
    rows = list(rows)
    if not rows or not all(isinstance(r, Mapping) and "controller" in r for r in rows):
        raise FigureError("Monte Carlo rows must be a non-empty list of dicts (or a DataFrame) "
                          "with a 'controller' key and the metrics rmse_m, min_clearance_m")
    return rows


def _finite(values: Iterable[Any]) -> NDArray:
    out = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return out[np.isfinite(out)]


def plot_monte_carlo(rows: Any, path: str | Path, *, bins: int = 30,
                     dpi: int = DPI) -> FigureFiles:
    """Histograms of RMSE [mm] and min clearance [mm] over Monte Carlo runs, per controller.

    ``rows``: campaign rows (dicts or a DataFrame, ``testbed.campaign.run.read_results``);
    null or NaN metrics (failed runs) are left out and counted. ``data[name]``: ``rmse_m``,
    ``min_clearance_m`` (the finite values plotted [m]), ``n_runs``, ``n_missing``.
    """
    records = _rows(rows)
    names = list(dict.fromkeys(str(r["controller"]) for r in records))
    data: dict[str, Any] = {}
    for name in names:
        mine = [r for r in records if str(r["controller"]) == name]
        rmse, clear = (_finite(r.get(key) for r in mine) for key in ("rmse_m", "min_clearance_m"))
        data[name] = {"rmse_m": rmse, "min_clearance_m": clear, "n_runs": len(mine),
                      "n_missing": len(mine) - min(len(rmse), len(clear))}
    fig = Figure(figsize=(9.0, 1.0 + 1.8 * len(names)), layout="constrained")
    axes = fig.subplots(len(names), 2, squeeze=False)
    for row, name in enumerate(names):
        for ax, key, label in ((axes[row, 0], "rmse_m", "tracking RMSE [mm]"),
                               (axes[row, 1], "min_clearance_m", "min clearance [mm]")):
            values = MM * data[name][key]
            if values.size:
                ax.hist(values, bins=bins, color=f"C{row}", alpha=0.8,
                        label=f"{name}: median {np.median(values):.2f} mm, n = {values.size}")
                ax.legend(fontsize=7)
            ax.set(xlabel=label, ylabel="runs [-]")
            ax.locator_params(axis="x", nbins=5)
            ax.grid(True, alpha=0.3)
    fig.suptitle("Monte Carlo: per-run RMSE and min clearance to the obstacle surface, "
                 "per controller (own bins per panel)", fontsize=9)
    return save(fig, path, data, dpi)
