"""Fig. 9: applied torque against time and clearance, and where the safety mechanism acts.

Where safety acts is what the controller itself reported, step by step, in the run log
(``RunLog.safety_active``, with ``RunLog.safety_kind`` saying what it marks: the CBF filter's
constraint binding, the DSA-mu safety signal on, MPC's obstacle rows binding; see
``controllers.base``): read, never re-derived from the log with default parameters.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from testbed.runner.log import RunResult
from testbed.study.figures.common import DPI, MM, OBST, RING, FigureFiles, pick, save

#: Controllers per row of Fig. 9 (each takes a colour-map panel above a ||tau||(t) panel).
TORQUE_COLUMNS = 3


def logged_activity(run: RunResult) -> tuple[NDArray[np.bool_] | None, str | None]:
    """The steps where the run's safety mechanism acted, as its controller logged them.

    Returns
    -------
    active : array of bool (N,) or None
        ``run.log.safety_active``; None when the controller reports no safety diagnostics.
    kind : str or None
        What it marks (``run.log.safety_kind``), None with ``active``.

    """
    active = run.log.safety_active
    if active is None:
        return None, None
    return np.asarray(active, dtype=bool), run.log.safety_kind or "safety acting"


def _activity(run: RunResult, name: str, given: Mapping[str, NDArray[np.bool_]] | None
              ) -> tuple[NDArray[np.bool_] | None, str | None]:
    if given is not None and name in given:
        return np.asarray(given[name], dtype=bool), "given"
    return logged_activity(run)


def plot_torque_surfaces(runs: Mapping[str, RunResult], path: str | Path,
                         names: Sequence[str] | None = None, *,
                         activity: Mapping[str, NDArray[np.bool_]] | None = None,
                         dpi: int = DPI) -> FigureFiles:
    """Fig. 9: applied torque ||tau|| [N m] against time and clearance, one column per run.

    Top: each step a point at (t, clearance to the obstacle surface) coloured by ||tau||_2
    (log scale, shared). Bottom: ||tau||(t). Steps where safety acts are marked (black in the
    top row, shaded in the bottom one): those the controller logged as ``safety_active``
    (:func:`logged_activity`; a CBF filter's binding steps, a DSA-mu safety signal's, MPC's
    binding obstacle rows), unless ``activity`` gives them per name.
    ``data[name]``: ``t_s``, ``clearance_m``, ``tau_nm`` (N, 3), ``tau_norm_nm``,
    ``safety_active`` (bool (N,) or None) and ``activity_kind``.
    """
    from matplotlib.colors import LogNorm

    chosen = pick(runs, names)
    n_cols = min(len(chosen), TORQUE_COLUMNS)
    n_blocks = -(-len(chosen) // n_cols)
    fig = Figure(figsize=(3.6 * n_cols + 1.2, 5.2 * n_blocks), layout="constrained")
    grid = fig.subplots(2 * n_blocks, n_cols, squeeze=False)
    for empty in range(len(chosen), n_blocks * n_cols):  # unused slots of the last row
        for ax in grid[2 * (empty // n_cols):2 * (empty // n_cols) + 2, empty % n_cols]:
            ax.set_visible(False)
    norms = {n: np.linalg.norm(r.log.tau, axis=1) for n, r in chosen.items()}
    top = max(float(np.max(v)) for v in norms.values())
    floor = max(1e-2, top / 1e3)  # [N m]: the colour scale spans three decades
    colour = LogNorm(vmin=floor, vmax=max(top, 1e-1))
    data: dict[str, Any] = {}
    scatter = None
    for i, (name, run) in enumerate(chosen.items()):
        col, block = i % n_cols, i // n_cols
        log, up, down = run.log, grid[2 * block, col], grid[2 * block + 1, col]
        active, kind = _activity(run, name, activity)
        scatter = up.scatter(log.t, MM * log.clearance, c=np.maximum(norms[name], floor),
                             s=2, cmap="viridis", norm=colour, rasterized=True)
        down.plot(log.t, norms[name], lw=0.9, color="C0", rasterized=True)
        if active is not None and active.any():
            up.scatter(log.t[active], MM * log.clearance[active], s=1, c="k", rasterized=True,
                       label=f"{kind}: {int(active.sum())} steps")
            down.fill_between(log.t, 0, 1, where=active, transform=down.get_xaxis_transform(),
                              color=RING, alpha=0.3, lw=0, label=kind)
            up.legend(fontsize=6, loc="upper right")
        up.axhline(MM * run.scenario.obstacle.safety_distance, color=OBST, ls="--", lw=1)
        up.set(title=name, ylabel="clearance [mm]" if col == 0 else None)
        down.set(xlabel="t [s]", ylabel="||tau|| [N m]" if col == 0 else None)
        for ax in (up, down):
            ax.grid(True, alpha=0.3)
        data[name] = {"t_s": log.t, "clearance_m": log.clearance, "tau_nm": log.tau,
                      "tau_norm_nm": norms[name], "safety_active": active, "activity_kind": kind}
    if scatter is not None:
        fig.colorbar(scatter, ax=list(grid.flat), label="||tau|| [N m]", shrink=0.6)
    fig.suptitle("Applied torque against time and clearance (dashed: h = 0; marked: safety "
                 "acting)", fontsize=9)
    return save(fig, path, data, dpi)
