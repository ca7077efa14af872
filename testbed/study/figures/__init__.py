"""The paper's figures (Sec. V, Figs. 2-10) and the Monte Carlo histograms, from run data.

Every ``plot_*`` function takes data (run results, analysis output, campaign rows) and a path
stem, writes ``STEM.png`` and ``STEM.svg``, and returns a :class:`FigureFiles` dict whose
``"data"`` holds exactly the arrays it plotted, in SI units (keys name the unit), so a test can
compare a figure with the metrics of the run it came from. Axes show mm where metres would be
unreadable. Matplotlib is used through ``matplotlib.figure.Figure`` (Agg), never ``pyplot``:
no global state, no display. Dense scatters are rasterized inside the SVG to keep it small.
:func:`make_all_figures` makes every figure its inputs allow.

Modules: :mod:`.workspace` (Figs. 2-6), :mod:`.time_series` (Figs. 7, 10), :mod:`.mu`
(Fig. 8), :mod:`.torque` (Fig. 9), :mod:`.monte_carlo` (histograms), :mod:`.common`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from testbed.runner.log import RunResult
from testbed.study.figures.common import DPI, PATH_CONTROLLERS, FigureFiles
from testbed.study.figures.monte_carlo import plot_monte_carlo
from testbed.study.figures.mu import plot_mu_bounds
from testbed.study.figures.time_series import plot_barrier, plot_tracking_error
from testbed.study.figures.torque import logged_activity, plot_torque_surfaces
from testbed.study.figures.workspace import arm_points, plot_paths, plot_safe_set

__all__ = ["PATH_CONTROLLERS", "FigureFiles", "arm_points", "logged_activity",
           "make_all_figures", "plot_barrier", "plot_monte_carlo", "plot_mu_bounds", "plot_paths",
           "plot_safe_set", "plot_torque_surfaces", "plot_tracking_error"]


def make_all_figures(runs: Mapping[str, RunResult], robustness: Mapping[str, Any] | None,
                     mc_rows: Any, out_dir: str | Path, *,
                     path_names: Sequence[str] = PATH_CONTROLLERS,
                     dpi: int = DPI) -> dict[str, FigureFiles]:
    """Every figure the inputs allow, under ``out_dir``; {figure name: :class:`FigureFiles`}.

    ``fig2_paths`` (the ``path_names`` present in ``runs``), ``fig3_safe_set`` (the first run's
    scenario), ``fig7_barrier``, ``fig9_torque``, ``fig10_tracking_error`` (all runs),
    ``fig8_mu_bounds`` (when ``robustness`` is given), ``mc_histograms`` (when ``mc_rows``
    holds rows).
    """
    out = Path(out_dir)
    figures: dict[str, FigureFiles] = {}
    if runs:
        present = [n for n in path_names if n in runs] or list(runs)[:3]
        figures["fig2_paths"] = plot_paths(runs, out / "fig2_paths", present, dpi=dpi)
        scenario = next(iter(runs.values())).scenario
        figures["fig3_safe_set"] = plot_safe_set(scenario, out / "fig3_safe_set", dpi=dpi)
        figures["fig7_barrier"] = plot_barrier(runs, out / "fig7_barrier", dpi=dpi)
        figures["fig9_torque"] = plot_torque_surfaces(runs, out / "fig9_torque", dpi=dpi)
        figures["fig10_tracking_error"] = plot_tracking_error(
            runs, out / "fig10_tracking_error", dpi=dpi)
    if robustness:
        figures["fig8_mu_bounds"] = plot_mu_bounds(robustness, out / "fig8_mu_bounds", dpi=dpi)
    if mc_rows is not None and len(mc_rows) > 0:
        figures["mc_histograms"] = plot_monte_carlo(mc_rows, out / "mc_histograms", dpi=dpi)
    return figures
