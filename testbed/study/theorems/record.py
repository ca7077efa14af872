"""The theorems' plain data: what the ledger lines read, built from stored results.

:func:`theorems_record` gathers the three checks into one JSON-ready dict (the ``theorems``
entry of a comparison, read by :mod:`testbed.study.ledger.theorems`):

- ``margin``: one row per (design, regime) from :func:`margin_row`: Theorem 1's margin, the
  Monte Carlo's exceedance summary, a rare-event estimate, the falsifier's worst inside and
  outside the box;
- ``chattering``: :func:`~testbed.study.theorems.runs.chattering_runs`'s data;
- ``tracking``: one row per design from :func:`tracking_row`: Corollary 1's bound beside the
  measured response to the disturbance.

The readers of stored results are here too: a campaign's min h per run
(:func:`campaign_min_h`) and the falsifier's worst inside / outside the box
(:func:`falsifier_worst`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from testbed.study.theorems.margin import PracticalMargin
from testbed.study.theorems.tracking_bound import TrackingBound
from testbed.study.theorems.verdict import PROBABILITY_LEVEL, exceedance_summary


def rows_min_h(rows: Iterable[Mapping[str, Any]], controller: str | None = None
               ) -> list[float | None]:
    """The min h [m] of each metrics row (of ``controller`` when given); a failed run is None."""
    return [None if r.get("diverged") or r.get("failure") is not None else r.get("min_h_m")
            for r in rows if controller is None or r.get("controller") == controller]


def campaign_min_h(directory: str | Path, controller: str | None = None) -> list[float | None]:
    """The min h per run of a stored campaign (``testbed.campaign``), verified on reading."""
    from testbed.campaign import read_results

    return rows_min_h(read_results(directory).to_pylist(), controller)


def falsifier_worst(results: Iterable[Mapping[str, Any]], controller: str
                    ) -> dict[str, float | None]:
    """The worst min h [m] of ``controller``'s searches (``falsify.json``), inside and outside.

    A search is *inside* the theorem's box when it searched no belief-error dimension (run
    with ``--belief-sigmas 0``, or on a scenario without a belief error); else it is outside.
    """
    out: dict[str, float | None] = {"inside_m": None, "outside_m": None}
    for r in results:
        if r.get("controller") != controller or r.get("objective") != "min_h":
            continue
        value = r["worst"]["objective"]
        belief = any(d["searched"] for d in r["dimensions"] if d["name"].startswith("belief"))
        key = "outside_m" if belief else "inside_m"
        best = out[key]
        if value is not None and (best is None or value < best):
            out[key] = float(value)
    return out


def margin_row(margin: PracticalMargin, regime: str, *,
               min_h: Sequence[float | None] | None = None,
               estimate: Mapping[str, Any] | None = None,
               falsified_inside_m: float | None = None,
               falsified_outside_m: float | None = None,
               level: float = PROBABILITY_LEVEL) -> dict[str, Any]:
    """One margin row: the margin and the physics it is judged by (``regime``: a label).

    ``min_h``: a campaign's min h per run (kept as its :func:`exceedance_summary` only);
    ``estimate``: a violation record's ``estimate`` (P(min h < 0)).
    """
    m = margin.margin_m
    return {"design": margin.reading.design, "regime": regime, "margin": margin.as_dict(),
            "monte_carlo": None if min_h is None else exceedance_summary(min_h, m, level),
            "estimate": None if estimate is None else dict(estimate),
            "falsified_inside_m": falsified_inside_m, "falsified_outside_m": falsified_outside_m,
            "level": level}


def tracking_row(bound: TrackingBound, response: Mapping[str, Any]) -> dict[str, Any]:
    """One tracking row: the bound and :func:`~testbed.study.theorems.runs.disturbance_response`."""
    return {"design": bound.design, "bound": bound.as_dict(), "measured": dict(response)}


def theorems_record(margins: Sequence[Mapping[str, Any]] = (),
                    chattering: Mapping[str, Any] | None = None,
                    tracking: Sequence[Mapping[str, Any]] = ()) -> dict[str, Any]:
    """The comparison's ``theorems`` entry (JSON-ready)."""
    return {"margin": [dict(m) for m in margins],
            "chattering": None if chattering is None else dict(chattering),
            "tracking": [dict(t) for t in tracking]}
