"""Summary statistics of a stored campaign, recomputed from its verified rows every time.

Failures are rows, not statistics: a *failed* run (it raised, or its controller could not be
built; its metrics are null) and a *diverged* run (stopped early by the runner) are counted on
their own and left out of the RMSE, clearance, barrier and CPU statistics, which describe the
*completed* runs only. The safety and success counts keep every stored run in their
denominator: "h<0 0/1000, failed 4/1000", never "0 % violations" over the 996 that finished.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: Columns of the printed summary: key, header, scale (None: a count "k/N" of the stored runs).
_COLUMNS: tuple[tuple[str, str, float | None], ...] = (
    ("failed", "failed", None), ("diverged", "diverged", None),
    ("safety_violations", "violation", None), ("collisions", "collision", None),
    ("successes", "success", None),
    ("rmse_mean_m", "RMSE [mm]", 1e3), ("rmse_std_m", "std [mm]", 1e3),
    ("rmse_p2_5_m", "p2.5 [mm]", 1e3), ("rmse_p97_5_m", "p97.5 [mm]", 1e3),
    ("min_clearance_m", "min clear [mm]", 1e3), ("cpu_ms_mean", "cpu [ms]", 1.0),
    ("cpu_ms_p95", "cpu p95 [ms]", 1.0), ("cpu_ms_max", "cpu max [ms]", 1.0),
)


def _stat(f: Callable[[np.ndarray], Any], values: np.ndarray, least: int = 1) -> float | None:
    return float(f(values)) if values.size >= least else None


def controller_stats(rows: list[dict[str, Any]], runs: int) -> dict[str, Any]:
    """Statistics of one controller's stored rows (``runs``: the campaign's runs per controller).

    Returns counts (``rows``, ``missing``, ``completed``, ``failed``, ``diverged``,
    ``collisions``, ``safety_violations``, ``successes``), rates over every stored run
    (``failed_rate``, ``collision_rate``, ``safety_violation_rate``, ``success_rate``) and, over
    the completed runs only, RMSE mean, std and 95 % interval [m], the minimum clearance and
    barrier value [m] and controller CPU time per step [ms] (mean of run means, mean of run
    p95s, max). A success is a completed run without collision and without h < 0.
    """
    failed = [r for r in rows if r.get("failure") is not None and not r.get("diverged")]
    diverged = [r for r in rows if r.get("diverged")]
    done = [r for r in rows if r.get("failure") is None and not r.get("diverged")]

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in done if r.get(key) is not None], dtype=float)

    n = len(rows)
    counts = {
        "rows": n, "missing": runs - n, "completed": len(done), "failed": len(failed),
        "diverged": len(diverged),
        "collisions": sum(bool(r.get("collision")) for r in rows),
        "safety_violations": sum(bool(r.get("safety_violation")) for r in rows),
        "successes": sum(not r.get("collision") and not r.get("safety_violation") for r in done),
    }
    rate = {f"{k}_rate": (counts[c] / n if n else None) for k, c in (
        ("failed", "failed"), ("diverged", "diverged"), ("collision", "collisions"),
        ("safety_violation", "safety_violations"), ("success", "successes"))}
    rmse = col("rmse_m")
    return {
        **counts, **rate,
        "rmse_mean_m": _stat(np.mean, rmse),
        "rmse_std_m": _stat(lambda v: np.std(v, ddof=1), rmse, 2),
        "rmse_p2_5_m": _stat(lambda v: np.percentile(v, 2.5), rmse),
        "rmse_p97_5_m": _stat(lambda v: np.percentile(v, 97.5), rmse),
        "min_clearance_m": _stat(np.min, col("min_clearance_m")),
        "min_h_m": _stat(np.min, col("min_h_m")),
        "cpu_ms_mean": _stat(np.mean, col("cpu_ms_mean")),
        "cpu_ms_p95": _stat(np.mean, col("cpu_ms_p95")),
        "cpu_ms_max": _stat(np.max, col("cpu_ms_max")),
    }


def summarize(out: str | Path, warn: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Per-controller summary of a campaign, computed from its verified results files.

    While a campaign writes ``out`` (its lock is held), this is a snapshot: the chunk files
    stored so far, each verified against a manifest read after the files were listed (so it
    holds their checksums); a file that still does not verify (written or replaced as it was
    read) is left out and named under ``"in_flight"``, and nothing is written into ``out``.

    Parameters
    ----------
    out : str or Path
        Campaign directory (read-only is fine). A deleted ``campaign.json`` is rebuilt from the
        chunk files (and written back, when ``warn`` is given and no campaign runs).
    warn : callable, optional
        Receives the warning of a rebuilt manifest.

    Returns
    -------
    dict
        ``{"scenario", "runs", "controllers": {name: controller_stats(...)}}``, plus
        ``"running"`` (the writer: pid, host, started) and ``"in_flight"`` ({file: reason})
        for a snapshot.

    Raises
    ------
    ResultsFileError
        On a damaged file when no campaign runs (the message names the recovery); while one
        runs, only if the manifest itself cannot be read (then: summarize again when it ends).

    """
    from testbed.campaign.store import lock_holder, open_manifest, read_results
    from testbed.errors import ResultsFileError

    out = Path(out)
    holder = lock_holder(out)
    in_flight: dict[str, str] = {}
    if holder is None:
        try:
            manifest = open_manifest(out, warn)
            rows = read_results(out, manifest).to_pylist()
        except ResultsFileError:
            holder = lock_holder(out)  # a campaign that started as we read: a snapshot
            if holder is None:
                raise
    if holder is not None:
        manifest, rows, in_flight = _snapshot(out, holder)
    spec = manifest.spec
    summary: dict[str, Any] = {"scenario": spec.scenario.name, "runs": spec.runs, "controllers": {
        name: controller_stats([r for r in rows if r.get("controller") == name], spec.runs)
        for name in spec.controllers}}
    if holder is not None:
        summary["running"] = holder
        summary["in_flight"] = in_flight
    return summary


def _snapshot(out: Path, holder: dict[str, Any]) -> tuple[Any, list[dict[str, Any]],
                                                          dict[str, str]]:
    """The rows stored so far in a directory a campaign is writing, and the files left out."""
    from testbed.campaign.store import describe_holder, iter_parts, open_manifest, verified_part
    from testbed.errors import ResultsFileError

    running = (f"a campaign is writing {out} ({describe_holder(holder)}): summarize again when "
               "it ends")
    bad: dict[str, str] = {}
    for attempt in range(4):
        parts = list(iter_parts(out))
        try:  # read after the listing: a chunk's checksum enters the manifest before its file
            manifest = open_manifest(out)
        except ResultsFileError as exc:
            raise ResultsFileError(f"{str(exc).split('; ')[0]}; {running}") from None
        chunks = {c.name: c for c in manifest.chunks()}
        tables, bad = [], {}
        for part in parts:
            try:
                tables.append(verified_part(part, manifest, chunks))
            except (ResultsFileError, OSError) as exc:  # replaced, or moved, as it was read
                bad[part.name] = str(exc).split("; recover with")[0]
        if not bad:
            break
        time.sleep(0.1 * (attempt + 1))
    rows = [r for t in tables for r in t.to_pylist()]
    order = {name: i for i, name in enumerate(manifest.spec.controllers)}
    rows.sort(key=lambda r: (order.get(r.get("controller"), len(order)), r.get("run", 0)))
    return manifest, rows, bad


def _cell(stats: dict[str, Any], key: str, scale: float | None) -> str:
    value = stats.get(key)
    if scale is None:
        return f"{value}/{stats['rows']}"
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value * scale:.4g}"


#: What the "success" column counts (the safety vocabulary of :mod:`testbed.runner.safety`).
SUCCESS_NOTE = ("success: a completed run with no violation (h < 0 at the true obstacle) and no "
                "collision (clearance < 0)")


def format_summary(summary: dict[str, Any]) -> str:
    """Plain-text table of :func:`summarize` output."""
    header = ["controller"] + [h for _, h, _ in _COLUMNS]
    body = [[name] + [_cell(stats, k, s) for k, _, s in _COLUMNS]
            for name, stats in summary["controllers"].items()]
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True))
             for r in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    missing = {n: s["missing"] for n, s in summary["controllers"].items() if s["missing"]}
    failed = {n: s["failed"] for n, s in summary["controllers"].items() if s["failed"]}
    title = f"scenario {summary['scenario']}, {summary['runs']} runs per controller"
    notes = ["counts are k/N over every stored run; RMSE, clearance and CPU over the completed "
             "runs only (failed and diverged runs excluded)", SUCCESS_NOTE]
    running = summary.get("running")
    after = " once the campaign has ended" if running is not None else ""
    if failed:
        notes.append(f"failed runs {failed}: see their 'failure' column; re-run them{after} with "
                     f"`python -m testbed montecarlo --resume --retry-failed --out DIR`")
    if running is not None:
        from testbed.campaign.store import describe_holder

        title += (f" -- a snapshot: a campaign is running ({describe_holder(running)}); do not "
                  "--resume it, summarize again when it ends")
        for reason in summary.get("in_flight", {}).values():
            notes.append(f"left out of this snapshot (being written as it was read): {reason}")
        if missing:
            notes.append(f"still running: {missing} runs not stored yet")
    elif missing:
        notes.append(f"incomplete: {missing} runs missing; continue with --resume")
    return "\n".join([title, *lines, *notes])
