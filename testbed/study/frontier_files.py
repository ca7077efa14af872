"""The frontier's files: its data, the matched-safety table and the Pareto figure.

``frontier.json`` holds every point, ``frontier.md`` the matched-safety tables, and
``frontier.png`` the RMSE against the violation rate and against the 0.1 % quantile of min h,
one curve per controller, with the belief-aware ideal's curve.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from testbed.errors import TestbedError  # noqa: E402
from testbed.study import fmt  # noqa: E402
from testbed.study.figures.common import FigureFiles, save  # noqa: E402
from testbed.study.frontier import (  # noqa: E402
    LOW_VIOLATION_RATE,
    SUCCESS_RATIO_TO_IDEAL,
    Frontier,
    matched,
)

#: Files written into the output folder.
FRONTIER_JSON, FRONTIER_MD, FRONTIER_PNG = "frontier.json", "frontier.md", "frontier.png"


def frontier_dict(frontier: Frontier) -> dict[str, Any]:
    """Plain data of the sweep and both matched-safety tables (JSON-ready)."""
    def point(p: Any) -> dict[str, Any] | None:
        return None if p is None else dataclasses.asdict(p) | {
            "violation_rate": p.violation_rate}

    def rows(rate: float) -> list[dict[str, Any]]:
        return [dict(r, point=point(r["point"])) for r in matched(frontier, rate)]

    return {
        "scenario": frontier.scenario.to_dict(), "runs": len(frontier.seeds),
        "seeds": frontier.seeds, "knobs": frontier.knobs, "defaults": frontier.defaults,
        "curves": {n: [point(p) for p in ps] for n, ps in frontier.curves.items()},
        "ideal": frontier.ideal.table(),
        "ideal_smallest_safe_margin_m": frontier.ideal.smallest_safe_margin(),
        "matched_zero": rows(0.0), "matched_low": rows(LOW_VIOLATION_RATE),
        "success_ratio_to_ideal": SUCCESS_RATIO_TO_IDEAL,
        "provenance": frontier.provenance,
        "code_versions": sorted({(p.get("code") or {}).get("source_sha256", "unknown")
                                 for p in frontier.provenance.values()}),
    }


def _pct(v: float | None) -> str:
    return "" if v is None else f"{100 * v:.1f} %"


def _mm(v: float | None) -> str:
    """A length in mm for a table whose header carries the unit."""
    return fmt.number(v, 1e3, 4)


def markdown(data: dict[str, Any]) -> str:
    """The matched-safety tables: zero violations, then at most 1 %."""
    lines = [f"# Matched safety on `{data['scenario']['name']}` ({data['runs']} runs per knob "
             "value, the same seeds for every controller)", "",
             "Violation: min h < 0 at the true obstacle, or a failed run. Ideal: the belief-aware "
             "ideal tracker at the smallest margin with at most the same violation rate on the "
             f"same seeds (smallest margin with none: "
             f"{fmt.mm(data['ideal_smallest_safe_margin_m'])}).", ""]
    versions = data.get("code_versions") or []
    if len(versions) > 1:
        lines += [f"Points made by {len(versions)} versions of the code (source sha256 "
                  + ", ".join(v[:12] for v in versions) + "); each point's is in "
                  "`frontier.json` (`provenance`).", ""]
    for key, title in (("matched_zero", "zero violations"),
                       ("matched_low", f"at most {LOW_VIOLATION_RATE:.0%} violations")):
        lines += [f"## Each controller at the smallest knob value with {title}", "",
                  "| controller | knob [mm] | violations | failed | RMSE [mm] | window RMSE [mm] "
                  "| max error [mm] | TV(u) window | ideal RMSE [mm] | ratio to ideal "
                  "| success vs ideal |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in data[key]:
            p, ideal = row["point"], row["ideal"]
            if p is None:
                lines.append(f"| {row['controller']} | none of the grid | | | | | | | | | |")
                continue
            lines.append(
                f"| {row['controller']} | {row['knob']} = {_mm(p['margin_m'])}"
                f"{' (grid floor)' if row.get('at_grid_floor') else ''} "
                f"| {p['violated']} / {p['runs']} | {p['failed']} | {_mm(p['rmse_m'])} "
                f"| {_mm(p['window_rmse_m'])} | {_mm(p['max_error_m'])} "
                f"| {fmt.number(p['tv_u_window'])} | {_mm(ideal['rmse_m'] if ideal else None)}"
                f" | {fmt.number(row['ratio_to_ideal'])} "
                f"| {_pct(row.get('success_rate_vs_ideal'))} |")
        lines.append("")
    lines += [f"Success vs ideal: the run completes, keeps min h >= 0, and its RMSE is at most "
              f"{SUCCESS_RATIO_TO_IDEAL:g} x the ideal's on the same seed (at the ideal's margin "
              "of the same violation level); fixed before the sweep was read.", ""]
    return "\n".join(lines)


def figure(data: dict[str, Any], path: Path) -> FigureFiles:
    """RMSE against violation rate and against the 0.1 % quantile of min h (PNG and SVG)."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    ideal = data["ideal"]
    for ax, key, scale, label in ((left, "violation_rate", 100, "runs violating h >= 0 [%]"),
                                  (right, "min_h_q001_m", 1e3, "0.1 % quantile of min h [mm]")):
        ax.plot([r[key] * scale for r in ideal], [r["rmse_m"] * 1e3 for r in ideal], "k--",
                lw=1.2, label="belief-aware ideal")
        for name, points in data["curves"].items():
            pts = [p for p in points if p["rmse_m"] is not None and p.get(key) is not None]
            ax.plot([p[key] * scale for p in pts], [p["rmse_m"] * 1e3 for p in pts], "o-",
                    ms=4, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("RMSE [mm]")
        ax.grid(alpha=0.3)
    rates = [p["violation_rate"] for pts in data["curves"].values() for p in pts
             if p.get("violation_rate") is not None]
    left.set_xlim(-0.1, max(2.0, 150 * max(rates, default=0.0)))  # the designs' range, in %
    top = max((p["rmse_m"] for pts in data["curves"].values() for p in pts
               if p["rmse_m"] is not None), default=None)
    if top is not None:
        left.set_ylim(0.0, 1.1e3 * top)
    right.axvline(0.0, color="0.5", lw=0.8)
    left.legend(fontsize=8)
    fig.suptitle(f"Matched safety on {data['scenario']['name']}: {data['runs']} runs per point")
    fig.tight_layout()
    files = save(fig, path, {"curves": data["curves"], "ideal": ideal}, dpi=110)
    plt.close(fig)
    return files


def write_frontier(frontier: Frontier, out: str | Path) -> tuple[dict[str, Any], FigureFiles]:
    """Write ``frontier.json``, ``frontier.md`` and the figure into ``out``.

    Returns
    -------
    (dict, FigureFiles)
        The JSON data and the figure's files (``frontier.png``, ``frontier.svg``).

    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = json.loads(json.dumps(frontier_dict(frontier), default=fmt.jsonable))
    (out / FRONTIER_JSON).write_text(json.dumps(data, indent=2) + "\n")
    (out / FRONTIER_MD).write_text(markdown(data) + "\n")
    return data, figure(data, out / FRONTIER_PNG)


def read_frontier(out: str | Path, scenario: Any | None = None) -> dict[str, Any]:
    """The data of a stored sweep (``OUT/frontier.json``), checked against ``scenario``.

    Raises
    ------
    TestbedError
        The file is missing or not a frontier, or it was swept on another scenario.

    """
    path = Path(out) / FRONTIER_JSON
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TestbedError(f"{path}: not a readable frontier ({exc}); run `python -m testbed "
                           "frontier --out DIR` first") from None
    if not isinstance(data, dict) or "matched_zero" not in data:
        raise TestbedError(f"{path}: not a frontier.json (no matched_zero table)")
    if scenario is not None and data["scenario"] != json.loads(
            json.dumps(scenario.to_dict(), default=fmt.jsonable)):
        raise TestbedError(f"{path}: swept on scenario {data['scenario'].get('name')!r}, not on "
                           f"this comparison's {scenario.name!r} (resolved settings differ)")
    return data
