"""Fig. 8: the mu upper and lower bounds against frequency, per design."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from testbed.errors import FigureError
from testbed.study.figures.common import DPI, FigureFiles, save


def _mu_rows(robustness: Mapping[str, Any]) -> tuple[NDArray, list[Mapping[str, Any]]]:
    """Frequency grid and per-design rows from ``analyze`` output or {name: row}."""
    if "designs" in robustness:
        rows = list(robustness["designs"])
    else:
        rows = [dict(row, design=row.get("design", name)) for name, row in robustness.items()
                if isinstance(row, Mapping)]
    if "omega" in robustness:
        omega = np.asarray(robustness["omega"], dtype=float)
    else:
        from testbed.design.analysis import GRID

        omega = GRID
    bad = [r.get("design") for r in rows if not {"mu_upper", "mu_lower"} <= set(r)
           or len(r["mu_upper"]) != len(omega) or len(r["mu_lower"]) != len(omega)]
    if bad or not rows:
        raise FigureError(f"robustness needs per-design mu_upper and mu_lower of length "
                          f"{len(omega)} (the omega grid); bad or missing: {bad or 'all'}")
    return omega, rows


def plot_mu_bounds(robustness: Mapping[str, Any], path: str | Path, *,
                   dpi: int = DPI) -> FigureFiles:
    """Fig. 8: mu upper (solid) and lower (dashed) bounds against frequency, per design.

    ``robustness``: the dict of :func:`testbed.design.analysis.robustness` (``omega`` and
    ``designs``), or {name: :func:`~testbed.design.analysis.design_robustness` row}.
    ``data[design]``: ``omega_rad_s``, ``mu_upper``, ``mu_lower``, ``mu_upper_peak``.
    """
    omega, rows = _mu_rows(robustness)
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    data: dict[str, Any] = {}
    for row in rows:
        up, lo = np.asarray(row["mu_upper"], float), np.asarray(row["mu_lower"], float)
        (line,) = ax.semilogx(omega, up, lw=1.4, label=f"{row['design']} upper "
                              f"(peak {np.max(up):.3f})")
        ax.semilogx(omega, lo, "--", lw=1.0, color=line.get_color(), label=f"{row['design']} lower")
        data[str(row["design"])] = {"omega_rad_s": omega, "mu_upper": up, "mu_lower": lo,
                                    "mu_upper_peak": float(np.max(up))}
    ax.axhline(1.0, color="k", lw=0.8, label="mu = 1")
    ax.set(xlabel="frequency [rad/s]", ylabel="mu [-]",
           title="Structured singular value on each design's certified model")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path, data, dpi)
