"""The ledger's reads of the comparison dict: every missing input is detected here and named.

A claim reads its numbers only through these functions. Where a number the claim needs is not
there (a controller without Monte Carlo rows, a failed single run, a None metric, a design
without a mu analysis) they raise :class:`MissingInput` with a message that names it, and
:func:`~testbed.study.ledger.judge.judge` writes the claim "not comparable" with that message.
Any other error (a wrong key, a wrong type) is a bug and raises.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from testbed.study.ledger.judge import Comparison, MissingInput

__all__ = ["MissingInput", "analysed", "analysis", "completed", "cpu", "mc", "mc_value",
           "not_analysed", "over_runs", "single", "single_row"]

def single_row(r: Comparison, name: str) -> Mapping[str, Any]:
    """The single-run metrics of ``name``; a missing or failed run raises :class:`MissingInput`."""
    row = r["single"].get(name)
    if row is None:
        raise MissingInput(f"no single run of {name}")
    if row["failure"] is not None or row["diverged"]:
        raise MissingInput(f"the single run of {name} failed ({row['failure']})")
    return row


def single(r: Comparison, name: str, key: str) -> Any:
    """One single-run metric of ``name`` (``r["single"][name][key]``), never None.

    Parameters
    ----------
    r : Comparison
        The comparison dict.
    name : str
        Controller.
    key : str
        A metric of the run (``rmse_m``, ``min_h_m``, ``degradation_pct``, ...); a key the
        row does not have is a bug (KeyError).

    Returns
    -------
    Any
        The value.

    Raises
    ------
    MissingInput
        The run is missing or failed, or the value is None.

    """
    value = single_row(r, name)[key]
    if value is None:
        raise MissingInput(f"no single-run {key} for {name}")
    return value


def mc(r: Comparison, name: str) -> Mapping[str, Any]:
    """The Monte Carlo statistics of ``name`` (``r["table_v"][name]``), with at least one row."""
    stats = r["table_v"].get(name)
    if stats is None or stats["runs"] == 0:
        raise MissingInput(f"no Monte Carlo rows for {name}")
    return stats


def mc_value(r: Comparison, name: str, key: str) -> Any:
    """One Monte Carlo statistic of ``name``, never None (none when no run completed)."""
    value = mc(r, name)[key]
    if value is None:
        raise MissingInput(f"no Monte Carlo {key} for {name} (no completed run)")
    return value


def completed(r: Comparison, name: str) -> tuple[int, int]:
    """(completed runs, failed or diverged runs) of ``name``'s Monte Carlo."""
    stats = mc(r, name)
    return stats["completed"], stats["failed"]


def over_runs(r: Comparison, name: str) -> str:
    """How many runs a Monte Carlo statistic of ``name`` is over, e.g. ``"996 runs, 4 failed"``."""
    done, failed = completed(r, name)
    return f"{done} runs, {failed} failed"


def analysed(r: Comparison, name: str) -> Mapping[str, Any] | None:
    """The robustness row of ``name`` when it holds its own mu analysis, else None."""
    row = r["robustness"].get(name)
    if row is None or row["robust_stability"] is None:
        return None
    return row


def not_analysed(r: Comparison, name: str) -> str:
    """Why ``name`` has no mu analysis: ``"mu_cbf not analysed: <the row's note>"``."""
    row = r["robustness"].get(name)
    note = str(row.get("note") or "") if row is not None else ""
    note = note.removeprefix("not analysed").lstrip(": ")
    return f"{name} not analysed" + (f": {note}" if note else "")


def analysis(r: Comparison, name: str, key: str) -> float:
    """One number of ``name``'s own mu analysis (``r["robustness"][name][key]``), never None."""
    row = analysed(r, name)
    if row is None:
        raise MissingInput(not_analysed(r, name))
    value = row[key]
    if value is None:
        raise MissingInput(f"no {key} for {name}")
    return float(value)


def cpu(r: Comparison, name: str) -> Mapping[str, float]:
    """The single-run per-call timing of ``name`` (``r["cpu_single_run"][name]``)."""
    stats = r["cpu_single_run"].get(name)
    if stats is None:
        raise MissingInput(f"no single-run timing for {name}")
    return stats
