"""Figures of the workspace: end-effector paths (Figs. 2, 4-6) and the safe set (Fig. 3)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import NDArray

from testbed.arm.kinematics import LINK_LENGTHS
from testbed.runner.log import RunResult
from testbed.scenarios import Scenario
from testbed.study.figures.common import (
    DPI,
    MM,
    PATH_CONTROLLERS,
    RING,
    SAFE,
    UNSAFE,
    FigureFiles,
    draw_workspace,
    pick,
    save,
    workspace_limits,
)

#: Grid points per axis of Fig. 3.
GRID_POINTS = 301


def arm_points(q: NDArray) -> NDArray:
    """Base, elbow, wrist and end-effector positions [m], shape (4, 2), of joint angles [rad]."""
    phi = np.cumsum(np.asarray(q, dtype=float))
    links = np.asarray(LINK_LENGTHS)[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    return np.vstack([np.zeros(2), np.cumsum(links, axis=0)])


def plot_paths(runs: Mapping[str, RunResult], path: str | Path,
               names: Sequence[str] = PATH_CONTROLLERS, *, dpi: int = DPI) -> FigureFiles:
    """Figs. 2, 4-6: end-effector path of each run, one panel per controller.

    Each panel shows the reference, the obstacle disc, the safety ring and the arm at the
    instant of min h. ``data[name]``: ``p_e_m`` (N, 2) [m] (the run's ``log.p_e``), ``t_s``,
    ``t_min_h_s``, ``arm_m`` (4, 2) [m]; ``data["reference_m"]`` [m].
    """
    chosen = pick(runs, names)
    first = next(iter(chosen.values()))
    at = {n: int(np.argmin(r.log.h)) for n, r in chosen.items()}
    arms = {n: arm_points(r.log.q[at[n]]) for n, r in chosen.items()}
    (x0, x1), (y0, y1) = workspace_limits(first.scenario, [*(r.log.p_e for r in chosen.values()),
                                                  first.log.p_ref, *arms.values()])
    fig = Figure(figsize=(4.0 * len(chosen), 4.0 * (y1 - y0) / (x1 - x0) + 0.9),
                 layout="constrained")
    axes = fig.subplots(1, len(chosen), squeeze=False)[0]
    data: dict[str, Any] = {"reference_m": first.log.p_ref,
                            "obstacle_centre_m": first.scenario.obstacle_centre}
    for ax, (name, run) in zip(axes, chosen.items(), strict=True):
        log, k, arm = run.log, at[name], arms[name]
        draw_workspace(ax, run.scenario, log.p_ref)
        ax.plot(log.p_e[:, 0], log.p_e[:, 1], color="C0", lw=1.4, label="end-effector")
        ax.plot(arm[:, 0], arm[:, 1], "o-", color="0.3", lw=2, ms=3,
                label=f"arm at min h (t = {log.t[k]:.2f} s)")
        ax.set_title(f"{name}: min h = {MM * log.h[k]:+.1f} mm")
        ax.set(xlim=(x0, x1), ylim=(y0, y1))
        data[name] = {"p_e_m": log.p_e, "t_s": log.t, "t_min_h_s": float(log.t[k]), "arm_m": arm}
    axes[0].legend(fontsize=7, loc="lower left")
    return save(fig, path, data, dpi)


def plot_safe_set(scenario: Scenario, path: str | Path, *, n_grid: int = GRID_POINTS,
                  dpi: int = DPI) -> FigureFiles:
    """Fig. 3: the safe set {h >= 0} in the workspace, h(p) = ||p - p_o|| - (R_o + d_s).

    Shaded inside the arm's reach (sum of the link lengths). ``data``: ``x_m``, ``y_m`` (grid
    axes [m]), ``h_m`` (n_grid, n_grid) barrier [m] on the grid (rows follow y), ``reachable``
    (bool mask of the shaded points), ``reference_m`` (one lap of the reference path [m]).
    """
    from testbed.arm.reference import sample_trajectory

    reach = float(sum(LINK_LENGTHS))
    centre, obs = scenario.obstacle_centre, scenario.obstacle
    ring = obs.radius + obs.safety_distance
    half = max(reach, abs(centre[0]) + ring, abs(centre[1]) + ring) + 0.05
    x = np.linspace(-half, half, n_grid)
    y = np.linspace(-half, half, n_grid)
    xx, yy = np.meshgrid(x, y)
    h = np.hypot(xx - centre[0], yy - centre[1]) - ring
    reachable = np.hypot(xx, yy) <= reach
    ref = sample_trajectory(scenario.path, 0.01, scenario.path.period_s + scenario.path.ramp_s).p
    fig = Figure(figsize=(5.6, 5.0), layout="constrained")
    ax = fig.subplots()
    ax.contourf(xx, yy, np.ma.masked_where(~reachable, h), levels=[h.min(), 0.0, h.max()],
                colors=[UNSAFE, SAFE])
    ax.contour(xx, yy, h, levels=[0.0], colors=[RING], linewidths=1.5)
    ax.add_patch(Circle((0, 0), reach, fill=False, ec="0.4", ls="-.",
                        label=f"reach {reach:g} m"))
    draw_workspace(ax, scenario, ref)
    ax.plot([], [], color=SAFE, lw=6, label="safe set h >= 0")
    ax.plot([], [], color=UNSAFE, lw=6, label="h < 0")
    ax.plot(0, 0, "ks", ms=5, label="base")
    ax.set_title(f"Safe set, {scenario.name}: h = ||p_e - p_o|| - (R_o + d_s)")
    ax.legend(fontsize=7, loc="lower left")
    return save(fig, path, {"x_m": x, "y_m": y, "h_m": h, "reachable": reachable,
                             "reference_m": ref}, dpi)
