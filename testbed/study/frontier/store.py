"""The frontier's files: its data as plain JSON, written and read back.

``frontier.json`` holds every point and both matched-safety tables (:func:`frontier_dict`);
:func:`write_frontier` writes it beside ``frontier.md`` (:mod:`testbed.study.frontier.tables`)
and ``frontier.png`` / ``.svg`` (:mod:`testbed.study.frontier.figure`); :func:`read_frontier`
reads a stored sweep back for the comparison at matched safety.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study import fmt
from testbed.study.figures.common import FigureFiles
from testbed.study.frontier.figure import figure
from testbed.study.frontier.sweep import (
    LOW_VIOLATION_RATE,
    SUCCESS_RATIO_TO_IDEAL,
    Frontier,
    Point,
    matched,
)
from testbed.study.frontier.tables import markdown

#: Files written into the output folder.
FRONTIER_JSON, FRONTIER_MD, FRONTIER_PNG = "frontier.json", "frontier.md", "frontier.png"


def frontier_dict(frontier: Frontier) -> dict[str, Any]:
    """Plain data of the sweep and both matched-safety tables (JSON-ready).

    Lengths in metres, rates as fractions; ``matched_zero`` and ``matched_low`` are the tables
    at zero violations and at most :data:`LOW_VIOLATION_RATE`.
    """
    def point(p: Point | None) -> dict[str, Any] | None:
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


def read_frontier(out: str | Path, scenario: Scenario | None = None) -> dict[str, Any]:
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
