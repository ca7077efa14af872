"""The falsifier's convergence figure: worst objective against simulations.

Each candidate's objective, the search's running worst, the Monte Carlo's running worst on the
same budget, the nominal draw and the mu worst case mapped into the box; lengths in mm. Drawn
on a ``matplotlib.figure.Figure`` (no pyplot, no backend chosen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from testbed.study.falsify.trace import search_running_worst

#: Plotted unit of the objective: millimetres per metre.
_MM = 1e3


def _mm(values: list[float | None]) -> list[float]:
    """Values [m] in mm, NaN where there is none (a gap in the curve)."""
    return [np.nan if v is None else _MM * v for v in values]


def convergence_figure(data: dict[str, Any], path: Path) -> None:
    """Write ``path`` (PNG, 110 dpi): the search's convergence beside the Monte Carlo's.

    Parameters
    ----------
    data : dict
        A search's data (:func:`testbed.study.falsify.store.result_dict`), SI units.
    path : Path
        The PNG to write.

    """
    search, run = search_running_worst(data)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    n = np.arange(1, len(search) + 1)
    ax.plot(n, _mm([e["objective"] for e in search]), ".", color="0.6", ms=3,
            label="each candidate")
    ax.step(n, _mm(run), where="post", label=f"{data['optimizer']} worst so far")
    mc = data["monte_carlo"]
    if mc:
        ax.step(np.arange(1, mc["runs"] + 1), _mm(mc["running_worst"]), where="post",
                label="Monte Carlo worst so far")
    if data["nominal_objective"] is not None:
        ax.axhline(_MM * data["nominal_objective"], ls=":", color="k", lw=0.8,
                   label="nominal draw")
    if data["mu"] and data["mu"].get("objective") is not None:
        ax.axhline(_MM * data["mu"]["objective"], ls="--", color="tab:red", lw=0.8,
                   label="mu worst Delta, mapped")
    if data["objective"] == "min_h":
        ax.axhline(0.0, color="k", lw=1.2)
    ax.set_xlabel("simulations")
    ax.set_ylabel(f"{data['metric'].removesuffix('_m')} [mm]")
    ax.set_title(f"Falsification of {data['controller']} on {data['scenario']['name']}")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
