"""The decisive figure: RMSE against violation probability (log axis), with intervals.

One point per design at its matched knob (the interval of P as a horizontal bar, the RMSE's
standard error as a vertical one), the ideal at its matched margin, and p* as a vertical line.
Drawn on a ``matplotlib.figure.Figure`` (no pyplot, no backend chosen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from testbed.study.figures.common import FigureFiles, save


def _points(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The plotted points: name, P with its interval, RMSE and its SE [m]."""
    out = []
    for row in data["rows"]:
        t = row["tracking"]
        if t is None or t["rmse_m"] is None:
            continue
        if row["controller"] == "ideal":
            p = lo = hi = row["exact_probability"]
        else:
            e = row["search"]["point"]["estimate"]
            p, lo, hi = e["probability"], e["lower"], e["upper"]
            if hi != hi:  # no interval: plotted at the level's floor
                continue
        out.append({"controller": row["controller"], "p": p, "lower": lo, "upper": hi,
                    "rmse_m": t["rmse_m"], "rmse_se_m": t["rmse_se_m"] or 0.0})
    return out


def figure(data: dict[str, Any], path: Path) -> FigureFiles:
    """Write ``STEM.png`` and ``STEM.svg`` of the matched study's ``data``."""
    fig = Figure(figsize=(7.5, 4.8))
    ax = fig.subplots()
    points = _points(data)
    for pt in points:
        ideal = pt["controller"] == "ideal"
        p = max(pt["p"], 1e-7)
        ax.errorbar([p], [pt["rmse_m"] * 1e3],
                    xerr=[[p - max(pt["lower"], 1e-7)], [pt["upper"] - p]],
                    yerr=[pt["rmse_se_m"] * 1e3], fmt="s" if ideal else "o",
                    color="k" if ideal else None, ms=6, capsize=3, label=pt["controller"])
        ax.annotate(pt["controller"], (p, pt["rmse_m"] * 1e3), textcoords="offset points",
                    xytext=(5, 4), fontsize=8)
    level = data["settings"]["p_star"]
    ax.axvline(level, color="0.4", ls="--", lw=1, label=f"p* = {level:g}")
    ax.set_xscale("log")
    ax.set_xlabel("P(min h < 0) at the matched knob (interval)")
    ax.set_ylabel("RMSE [mm] (+- standard error)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Matched safety on {data['scenario']['name']} at p* = {level:g}")
    fig.tight_layout()
    return save(fig, path, {"points": points, "p_star": level}, dpi=110)
