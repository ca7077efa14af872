"""The frontier's Markdown: the matched-safety tables of ``frontier.md``.

Each controller at the smallest knob value with zero violations, then with at most
:data:`testbed.study.frontier.sweep.LOW_VIOLATION_RATE`, beside the belief-aware ideal on the
same seeds. Numbers are written by :mod:`testbed.study.fmt`.
"""

from __future__ import annotations

from typing import Any

from testbed.study import fmt
from testbed.study.frontier.sweep import LOW_VIOLATION_RATE, SUCCESS_RATIO_TO_IDEAL

_COLUMNS = ("| controller | knob [mm] | violations | failed | RMSE [mm] | window RMSE [mm] "
            "| max error [mm] | TV(u) window | ideal RMSE [mm] | ratio to ideal "
            "| success vs ideal |")


def _pct(v: float | None) -> str:
    """A fraction as a percentage with one decimal, e.g. ``"12.5 %"``; empty for None."""
    return "" if v is None else f"{100 * v:.1f} %"


def _mm(v: float | None) -> str:
    """A length [m] in mm for a table whose header carries the unit."""
    return fmt.number(v, 1e3, 4)


def _row(row: dict[str, Any]) -> str:
    """One controller's line of a matched-safety table."""
    p, ideal = row["point"], row["ideal"]
    if p is None:
        return f"| {row['controller']} | none of the grid | | | | | | | | | |"
    return (f"| {row['controller']} | {row['knob']} = {_mm(p['margin_m'])}"
            f"{' (grid floor)' if row.get('at_grid_floor') else ''} "
            f"| {p['violated']} / {p['runs']} | {p['failed']} | {_mm(p['rmse_m'])} "
            f"| {_mm(p['window_rmse_m'])} | {_mm(p['max_error_m'])} "
            f"| {fmt.number(p['tv_u_window'])} | {_mm(ideal['rmse_m'] if ideal else None)}"
            f" | {fmt.number(row['ratio_to_ideal'])} "
            f"| {_pct(row.get('success_rate_vs_ideal'))} |")


def markdown(data: dict[str, Any]) -> str:
    """The matched-safety tables: zero violations, then at most 1 %.

    Parameters
    ----------
    data : dict
        The frontier's data (:func:`testbed.study.frontier.store.frontier_dict`), SI units.

    Returns
    -------
    str
        The text of ``frontier.md`` (without its final newline).

    """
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
        lines += [f"## Each controller at the smallest knob value with {title}", "", _COLUMNS,
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        lines += [_row(row) for row in data[key]]
        lines.append("")
    lines += [f"Success vs ideal: the run completes, keeps min h >= 0, and its RMSE is at most "
              f"{SUCCESS_RATIO_TO_IDEAL:g} x the ideal's on the same seed (at the ideal's margin "
              "of the same violation level); fixed before the sweep was read.", ""]
    return "\n".join(lines)
