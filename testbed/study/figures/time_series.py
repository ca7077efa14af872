"""Figures against time: the barrier h(t) (Fig. 7) and the tracking error (Fig. 10)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from testbed.runner.log import RunResult
from testbed.runner.metrics import tracking_error
from testbed.study.figures.common import DPI, MM, FigureFiles, pick, save

#: Lower limit of the log-scale error axis of Fig. 10 [mm] (the error starts at ~0).
ERR_FLOOR_MM = 1e-3


def plot_barrier(runs: Mapping[str, RunResult], path: str | Path,
                 names: Sequence[str] | None = None, *, dpi: int = DPI) -> FigureFiles:
    """Fig. 7: h(t) [mm] of every run, with h = 0 and each run's minimum marked.

    ``data[name]``: ``t_s``, ``h_m`` (the run's ``log.h``), ``min_h_m``.
    """
    chosen = pick(runs, names)
    fig = Figure(figsize=(7.5, 4.0), layout="constrained")
    ax = fig.subplots()
    data: dict[str, Any] = {}
    for name, run in chosen.items():
        k = int(np.argmin(run.log.h))
        (line,) = ax.plot(run.log.t, MM * run.log.h, lw=1.2,
                          label=f"{name} (min {MM * run.log.h[k]:+.1f} mm)")
        ax.plot(run.log.t[k], MM * run.log.h[k], "v", color=line.get_color(), ms=5)
        data[name] = {"t_s": run.log.t, "h_m": run.log.h, "min_h_m": float(run.log.h[k])}
    ax.axhline(0.0, color="k", lw=1.0, ls="--", label="h = 0")
    ax.set(xlabel="t [s]", ylabel="h [mm]", title="Barrier h(t) at the true obstacle")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path, data, dpi)


def plot_tracking_error(runs: Mapping[str, RunResult], path: str | Path,
                        names: Sequence[str] | None = None, *, dpi: int = DPI) -> FigureFiles:
    """Fig. 10: tracking error ||p_e - p_ref|| [mm] per controller, the disturbance shaded.

    ``data[name]``: ``t_s``, ``error_m`` (:func:`testbed.runner.metrics.tracking_error` of the log;
    its RMS is ``rmse_m``), ``peak_in_window_m`` (max over the disturbance window, NaN when the
    run does not reach it); ``data["window_s"]``.
    """
    chosen = pick(runs, names)
    dist = next(iter(chosen.values())).scenario.disturbance
    window = (float(dist.start_s), float(dist.end_s))
    fig = Figure(figsize=(7.5, 4.0), layout="constrained")
    ax = fig.subplots()
    if dist.enabled:
        ax.axvspan(*window, color="0.85", label=f"disturbance {window[0]:g}-{window[1]:g} s")
    data: dict[str, Any] = {"window_s": window}
    for name, run in chosen.items():
        err = tracking_error(run.log)
        inside = (run.log.t >= window[0]) & (run.log.t <= window[1])
        ax.plot(run.log.t, MM * err, lw=1.1, label=name)
        data[name] = {"t_s": run.log.t, "error_m": err,
                      "peak_in_window_m": float(np.max(err[inside])) if inside.any() else np.nan}
    ax.set_yscale("log")
    ax.set_ylim(bottom=ERR_FLOOR_MM)
    ax.set(xlabel="t [s]", ylabel="||p_e - p_ref|| [mm]", title="End-effector tracking error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path, data, dpi)
