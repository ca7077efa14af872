"""Fig. 9: applied torque against time and clearance, and where the safety mechanism acts.

Safety acting is read off the logs: the CBF constraint binding (:func:`cbf_activity`) or the
DSA-mu safety signal on (:func:`safety_activity`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from controllers.cbf import DEFAULT_DISTANCE_MARGIN, DEFAULT_GAMMA_CBF
from testbed.arm.kinematics import Barrier
from testbed.runner.log import RunResult
from testbed.study.figures.common import DPI, MM, OBST, RING, FigureFiles, pick, save

#: Residual |grad h . u - b| [m/s] below which the CBF constraint is read as binding: binding
#: steps sit at <= 1e-9 (the QP's accuracy), free steps at >= 1e-3 on `paper` (measured).
ACTIVE_TOL = 1e-6
#: Controllers per row of Fig. 9 (each takes a colour-map panel above a ||tau||(t) panel).
TORQUE_COLUMNS = 3


def _believed_barrier(run: RunResult) -> Barrier:
    belief = (run.realization.obstacle_belief if run.realization is not None
              else np.asarray(run.scenario.obstacle_centre))
    obs = run.scenario.obstacle
    return Barrier((float(belief[0]), float(belief[1])), obs.radius, obs.safety_distance)


def cbf_activity(run: RunResult, *, gamma: float = DEFAULT_GAMMA_CBF,
                 distance_margin: float = DEFAULT_DISTANCE_MARGIN,
                 tol: float = ACTIVE_TOL) -> NDArray[np.bool_]:
    """Steps where the CBF filter's constraint binds, read from the log of a filtered run.

    The filter returns u with a . u >= b, a = grad h(q) [m/rad], b = -gamma (h(q) - d_m)
    [m/s], at the measured q and the believed obstacle; it moves u_nom only when the constraint
    binds, and then a . u = b to solver accuracy. So the steps with |a . u - b| < ``tol`` [m/s]
    are the active ones (equal to ``CBFFilter.stats.active``, tested). ``gamma`` [1/s] and
    ``distance_margin`` [m] must be the filter's (defaults: those of ``mu_cbf``).
    """
    barrier = _believed_barrier(run)
    q = run.log.q_measured
    residual = np.einsum("ij,ij->i", barrier.gradient(q), run.log.u) + gamma * (
        barrier.h(q) - distance_margin)
    return np.abs(residual) < tol


def safety_activity(run: RunResult, activation_m: float) -> NDArray[np.bool_]:
    """Steps where a DSA-mu safety signal is on: believed h(q_measured) < ``activation_m`` [m]."""
    return _believed_barrier(run).h(run.log.q_measured) < activation_m


def _safety_activation(name: str) -> float | None:
    """``activation_m`` [m] of a synthesized controller's safety input, None without one."""
    from controllers.registry import SYNTHESIZED_DIR

    sidecar = SYNTHESIZED_DIR / f"{name}.json"
    if not sidecar.is_file():
        return None
    params = json.loads(sidecar.read_text()).get("input_params", {})
    value = params.get("safety_signal", {}).get("activation_m")
    return None if value is None else float(value)


def _activity(run: RunResult, name: str, given: Mapping[str, NDArray[np.bool_]] | None
              ) -> tuple[NDArray[np.bool_] | None, str | None]:
    if given is not None and name in given:
        return np.asarray(given[name], dtype=bool), "given"
    if name.endswith("_cbf"):
        return cbf_activity(run), "CBF constraint binding"
    if (h_act := _safety_activation(name)) is not None:
        return safety_activity(run, h_act), f"safety signal on (h < {MM * h_act:g} mm)"
    return None, None


def plot_torque_surfaces(runs: Mapping[str, RunResult], path: str | Path,
                         names: Sequence[str] | None = None, *,
                         activity: Mapping[str, NDArray[np.bool_]] | None = None,
                         dpi: int = DPI) -> FigureFiles:
    """Fig. 9: applied torque ||tau|| [N m] against time and clearance, one column per run.

    Top: each step a point at (t, clearance to the obstacle surface) coloured by ||tau||_2
    (log scale, shared). Bottom: ||tau||(t). Steps where safety acts are marked (black in the
    top row, shaded in the bottom one): the CBF constraint binding (:func:`cbf_activity`, for
    names ending in ``_cbf``) or the DSA-mu safety signal on (:func:`safety_activity`, for
    designs with a ``safety_signal`` input), unless ``activity`` gives them per name.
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
