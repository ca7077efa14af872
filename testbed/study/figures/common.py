"""What every figure shares: the files it writes, the workspace drawing, units and colours.

Lengths are plotted in mm where metres would be unreadable (:data:`MM` [mm/m]); a figure is
written as ``STEM.png`` (at :data:`DPI`) and ``STEM.svg`` by :func:`save`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import NDArray

from testbed.errors import FigureError
from testbed.runner.log import RunResult
from testbed.scenarios import Scenario

#: The controllers of Figs. 4-6 (DSA-mu, cascaded mu-CBF, classical mu).
PATH_CONTROLLERS: tuple[str, ...] = ("dsa_mu", "mu_cbf", "mu")
#: Resolution of the PNGs [dots per inch].
DPI = 120
#: Millimetres per metre (plotted lengths).
MM = 1e3
#: Colours: safe set, h < 0, obstacle, safety ring, reference path.
SAFE, UNSAFE, OBST, RING, REF = "#d9f0d3", "#f4cccc", "#c0392b", "#e67e22", "#2e8b2e"


class FigureFiles(TypedDict):
    """What one figure wrote: ``png`` and ``svg`` paths and the plotted ``data`` (SI units)."""

    png: Path
    svg: Path
    data: dict[str, Any]


def save(fig: Figure, stem: str | Path, data: dict[str, Any], dpi: int) -> FigureFiles:
    """Write ``fig`` as ``STEM.png`` (``dpi`` [1/inch]) and ``STEM.svg``; paths and ``data``."""
    base = Path(stem)
    base = base.with_suffix("") if base.suffix in (".png", ".svg") else base
    base.parent.mkdir(parents=True, exist_ok=True)
    png, svg = base.with_name(base.name + ".png"), base.with_name(base.name + ".svg")
    fig.savefig(png, dpi=dpi)
    fig.set_layout_engine("none")  # keep the layout just computed: the SVG needs no second one
    fig.savefig(svg)
    return FigureFiles(png=png, svg=svg, data=data)


def pick(runs: Mapping[str, RunResult], names: Sequence[str] | None) -> dict[str, RunResult]:
    """The runs of ``names`` (all when None), in that order; FigureError if one is missing."""
    names = list(runs) if names is None else list(names)
    missing = [n for n in names if n not in runs]
    if missing or not names:
        raise FigureError(f"runs for {missing or 'at least one controller'} are needed; "
                          f"given: {sorted(runs)}")
    return {n: runs[n] for n in names}


def draw_workspace(ax: Axes, scenario: Scenario, reference: NDArray) -> None:
    """Obstacle disc R_o, safety ring R_o + d_s and the reference path, in metres."""
    centre, obs = scenario.obstacle_centre, scenario.obstacle
    ax.add_patch(Circle(centre, obs.radius + obs.safety_distance, fc=RING, alpha=0.3,
                        ec=RING, ls="--", label="safety ring $R_o + d_s$"))
    ax.add_patch(Circle(centre, obs.radius, fc=OBST, alpha=0.8, label="obstacle $R_o$"))
    ax.plot(reference[:, 0], reference[:, 1], color=REF, lw=1.2, ls=":", label="reference")
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal")
    ax.grid(True, alpha=0.3)


def workspace_limits(scenario: Scenario, paths: list[NDArray]
                     ) -> tuple[tuple[float, float], ...]:
    """Axis limits [m] holding the base, the paths and the safety ring, with a 5 cm margin."""
    c, ring = scenario.obstacle_centre, scenario.obstacle.radius + scenario.obstacle.safety_distance
    pts = np.vstack([np.zeros((1, 2)), *paths, [[c[0] - ring, c[1] - ring], [c[0] + ring,
                                                                         c[1] + ring]]])
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))
