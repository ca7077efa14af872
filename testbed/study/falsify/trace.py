"""A search's trace: the running worst objective, and ``trace.csv`` (a row per simulation).

Both the files (:mod:`testbed.study.falsify.store`) and the convergence figure
(:mod:`testbed.study.falsify.figure`) read the running worst from here.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from testbed.study.falsify.search import OBJECTIVES


def running_worst(values: Sequence[float | None], sign: float) -> list[float | None]:
    """Running worst: at each index the minimum of ``sign * value`` so far, in value units.

    ``sign`` is the objective's (:data:`testbed.study.falsify.search.OBJECTIVES`): +1 when a
    smaller value is worse (min h [m]), -1 when a larger one is. None values are skipped.
    """
    out, best = [], None
    for v in values:
        if v is not None and (best is None or sign * v < sign * best):
            best = v
        out.append(best)
    return out


def search_running_worst(data: dict[str, Any]) -> tuple[list[dict[str, Any]], list[float | None]]:
    """The search's own evaluations (no nominal or extra draws) and their running worst."""
    search = [e for e in data["evaluations"] if e["source"] == "search"]
    sign = OBJECTIVES[data["objective"]][1]
    return search, running_worst([e["objective"] for e in search], sign)


def write_trace_csv(data: dict[str, Any], path: Path) -> None:
    """``trace.csv``: every simulation, its objective, the search's worst so far, its values.

    Objective and values are written with ``repr`` (exact round trip), in their SI units.
    """
    names = [d["name"] for d in data["dimensions"]]
    search, run = search_running_worst(data)
    worst = dict(zip((e["index"] for e in search), run, strict=True))
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "generation", "source", data["metric"], "worst_so_far", "failure",
                    *names])
        for e in data["evaluations"]:
            w.writerow([e["index"], e["generation"], e["source"], repr(e["objective"]),
                        repr(worst.get(e["index"])), e["failure"] or "",
                        *(repr(e["values"][n]) for n in names)])
