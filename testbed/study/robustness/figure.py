"""Fig. 8: mu upper and lower bounds against frequency, on each design's certified model.

Drawn on a ``matplotlib.figure.Figure`` (no pyplot, no backend chosen) and written as PNG and
SVG by :func:`testbed.study.figures.common.save`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from testbed.study.figures.common import FigureFiles, save


def mu_bounds_figure(rows: list[dict[str, Any]], omega: Sequence[float],
                     path: Path) -> FigureFiles:
    """Write ``path`` (PNG, 110 dpi) and its SVG: mu bounds [-] against frequency [rad/s].

    Parameters
    ----------
    rows : list of dict
        One per design: ``design``, ``mu_upper`` and ``mu_lower`` on ``omega``.
    omega : sequence of float
        The frequency grid [rad/s].
    path : Path
        ``STEM.png``; ``STEM.svg`` is written beside it.

    """
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for r in rows:
        (line,) = ax.semilogx(omega, r["mu_upper"], label=f"{r['design']} upper")
        ax.semilogx(omega, r["mu_lower"], "--", color=line.get_color(),
                    label=f"{r['design']} lower")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu [-]")
    ax.set_title("Structured singular value on each design's certified model")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return save(fig, path, {"omega": list(omega), "designs": [r["design"] for r in rows]},
                dpi=110)
