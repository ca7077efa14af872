"""The frontier's Pareto figure: RMSE against the violation rate and against min h's tail.

One curve per controller (a point per knob value) beside the belief-aware ideal's curve; the
data is :func:`testbed.study.frontier.store.frontier_dict`'s. Drawn on a
``matplotlib.figure.Figure`` (no pyplot, no backend chosen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from testbed.study.figures.common import FigureFiles, save


def figure(data: dict[str, Any], path: Path) -> FigureFiles:
    """RMSE [mm] against violation rate [%] and against the 0.1 % quantile of min h [mm].

    Parameters
    ----------
    data : dict
        The frontier's data (``curves``, ``ideal``, ``scenario``, ``runs``), SI units.
    path : Path
        ``STEM.png``; ``STEM.svg`` is written beside it.

    Returns
    -------
    FigureFiles
        The PNG and SVG paths and the plotted curves.

    """
    fig = Figure(figsize=(11, 4.2))
    left, right = fig.subplots(1, 2)
    ideal = data["ideal"]
    for ax, key, scale, label in ((left, "violation_rate", 100, "runs violating h >= 0 [%]"),
                                  (right, "min_h_q001_m", 1e3, "0.1 % quantile of min h [mm]")):
        ax.plot([r[key] * scale for r in ideal], [r["rmse_m"] * 1e3 for r in ideal], "k--",
                lw=1.2, label="belief-aware ideal")
        for name, points in data["curves"].items():
            pts = [p for p in points if p["rmse_m"] is not None and p.get(key) is not None]
            ax.plot([p[key] * scale for p in pts], [p["rmse_m"] * 1e3 for p in pts], "o-",
                    ms=4, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("RMSE [mm]")
        ax.grid(alpha=0.3)
    rates = [p["violation_rate"] for pts in data["curves"].values() for p in pts
             if p.get("violation_rate") is not None]
    left.set_xlim(-0.1, max(2.0, 150 * max(rates, default=0.0)))  # the designs' range, in %
    top = max((p["rmse_m"] for pts in data["curves"].values() for p in pts
               if p["rmse_m"] is not None), default=None)
    if top is not None:
        left.set_ylim(0.0, 1.1e3 * top)
    right.axvline(0.0, color="0.5", lw=0.8)
    left.legend(fontsize=8)
    fig.suptitle(f"Matched safety on {data['scenario']['name']}: {data['runs']} runs per point")
    fig.tight_layout()
    return save(fig, path, {"curves": data["curves"], "ideal": ideal}, dpi=110)
