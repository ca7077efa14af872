"""What a sweep writes: sweep.json, sweep.md (the table beside Table IV), a figure per metric.

The table has one row per controller and, per point, the nominal RMSE [mm], the worst-corner
and the mean degradation [%]; the last column is the paper's Table IV degradation. A design run
outside its regime is marked with a dagger. One figure per metric (``sweep_<metric>.png`` and
``.svg``) against the sweep's points, one curve per controller.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from testbed.study import fmt
from testbed.study.figures.common import DPI, save
from testbed.study.paper import PAPER_TABLE_IV

#: The metrics plotted: (row key, axis label, scale to the plotted unit).
METRICS: tuple[tuple[str, str, float], ...] = (
    ("rmse_nominal_m", "RMSE on the nominal plant [mm]", 1e3),
    ("worst_corner_pct", "degradation, worst of 8 corners [%]", 1.0),
    ("mean_pct", "degradation, mean over corners and samples [%]", 1.0),
)
#: Mark of a design run outside its regime (its regime has none of its own).
FOREIGN = "\u2020"


def _cell(row: Mapping[str, Any] | None) -> list[str]:
    if row is None:
        return ["-", "-", "-"]
    mark = FOREIGN if row["foreign"] else ""
    return [f"{1e3 * row['rmse_nominal_m']:.3f}{mark}", f"{row['worst_corner_pct']:+.1f}",
            f"{row['mean_pct']:+.1f}"]


def sweep_table(result: Mapping[str, Any]) -> str:
    """The degradation table (Markdown) beside the paper's Table IV."""
    labels = [p["label"] for p in result["points"]]
    by = {(r["point"], r["controller"]): r for r in result["rows"]}
    head = ["controller"] + [f"{lab}: {what}" for lab in labels
                             for what in ("RMSE_0 [mm]", "worst [%]", "mean [%]")]
    head.append("paper Table IV [%]")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in result["controllers"]:
        cells = [c for lab in labels for c in _cell(by.get((lab, name)))]
        paper = PAPER_TABLE_IV.get(name)
        cells.append(fmt.pct(paper[3]) if paper else "-")
        lines.append("| " + " | ".join([name, *cells]) + " |")
    notes = [f"\n{FOREIGN}: the default regime's design, run outside its regime (the point's "
             "regime stores none of its own)."]
    notes += [f"- {s['point']}, {s['controller']}: not run: {s['reason']}"
              for s in result["skipped"]]
    return "\n".join(lines + notes) + "\n"


def _numeric(labels: Sequence[str]) -> list[float] | None:
    """The values of ``KEY=VALUE`` labels, or None when they are not all numbers."""
    try:
        return [float(lab.rpartition("=")[2]) for lab in labels]
    except ValueError:
        return None


def sweep_figures(result: Mapping[str, Any], out: Path) -> list[Path]:
    """One figure per metric against the points, one curve per controller; the PNG paths."""
    labels = [p["label"] for p in result["points"]]
    xs = _numeric(labels) if all("=" in lab for lab in labels) else None
    positions = xs if xs is not None else list(range(len(labels)))
    by = {(r["point"], r["controller"]): r for r in result["rows"]}
    written = []
    for key, label, scale in METRICS:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.subplots()
        data: dict[str, Any] = {"x": labels, "metric": key}
        for name in result["controllers"]:
            ys = [scale * by[(lab, name)][key] if (lab, name) in by else math.nan
                  for lab in labels]
            data[name] = ys
            ax.plot(positions, ys, marker="o", label=name)
        if xs is None:
            ax.set_xticks(positions, labels)
        elif min(xs) > 0 and max(xs) / min(xs) >= 10:
            ax.set_xscale("log")
        ax.set_xlabel(labels[0].rpartition("=")[0] if xs is not None else "regime")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        written.append(save(fig, out / f"sweep_{key}", data, DPI)["png"])
    return written


def write_sweep(result: Mapping[str, Any], out: str | Path) -> list[Path]:
    """``sweep.json``, ``sweep.md`` and the figures under ``out``; the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(result, indent=2, default=fmt.jsonable) + "\n")
    (out / "sweep.md").write_text("# Degradation sweep\n\n" + sweep_table(result))
    return [out / "sweep.json", out / "sweep.md", *sweep_figures(result, out)]
