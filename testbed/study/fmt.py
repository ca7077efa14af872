"""How the study writes numbers, verdicts and JSON: one version for the ledger, Markdown, report.

The ledger's text goes into ``numbers.json``, so these functions are part of the study's
deterministic output: change one and the reference numbers change.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from testbed.study.paper import VALUE_TOLERANCE

#: Verdicts of the claims ledger. A tie: an ordering claim the intervals cannot decide.
HOLDS, DOES_NOT_HOLD, NOT_COMPARABLE, TIE = "holds", "does not hold", "not comparable", "tie"
#: Every verdict, in the order the summaries count them.
VERDICTS: tuple[str, ...] = (HOLDS, DOES_NOT_HOLD, TIE, NOT_COMPARABLE)
#: What a missing value is written as.
MISSING = "-"


def number(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    """A table cell: ``v * scale`` to ``digits`` significant digits.

    Parameters
    ----------
    v : float, int, bool, str or None
        The value, in SI units (metres, seconds, a fraction) or already text.
    scale : float
        Factor to the unit of the column, e.g. 1e3 for [mm] from [m], 100 for [%] or [cm].
    digits : int
        Significant digits (``g`` format, so trailing zeros are dropped).

    Returns
    -------
    str
        ``"-"`` for None, ``"yes"`` / ``"no"`` for a bool, a string unchanged, otherwise the
        scaled number.

    """
    if v is None:
        return MISSING
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str):
        return v
    return f"{v * scale:.{digits}g}"


def mm(v: float | None) -> str:
    """A length [m] as millimetres with two decimals, e.g. ``"8.03 mm"``; ``"-"`` for None."""
    return MISSING if v is None else f"{1e3 * v:.2f} mm"


def cm(v: float | None) -> str:
    """A signed distance [m] as centimetres with sign and two decimals, e.g. ``"+1.52 cm"``."""
    return MISSING if v is None else f"{1e2 * v:+.2f} cm"


def robust_stability(row: Mapping[str, Any]) -> str:
    """The robust-stability cell of Table IV for one row of ``comparison["robustness"]``.

    Parameters
    ----------
    row : Mapping
        ``robust_stability`` (bool, or None when the design has no mu analysis of its own),
        ``common_rs_mu_peak`` (RS mu peak [-] on the common model) and ``note``.

    Returns
    -------
    str
        ``"yes, RS mu 0.812"`` (mu peak to three decimals), or the row's note (``"not
        analysed: ..."``) when the design was not analysed: no design borrows another's result.

    """
    if row.get("robust_stability") is None:
        return str(row.get("note") or "not analysed")
    peak = row.get("common_rs_mu_peak")
    text = MISSING if peak is None else f"{peak:.3f}"
    return f"{'yes' if row['robust_stability'] else 'no'}, RS mu {text}"


def pct(v: float | None) -> str:
    """A signed percentage with two decimals, e.g. ``"+8.90 %"``; ``"-"`` for None."""
    return MISSING if v is None else f"{v:+.2f} %"


def holds(condition: bool) -> str:
    """The verdict of an ordering or bound claim: ``"holds"`` or ``"does not hold"``."""
    return HOLDS if condition else DOES_NOT_HOLD


def at_least(ours: float, paper: float, unit: str = "%") -> tuple[str, str]:
    """The verdict of an "at least" claim (a reduction by X %) and its reason, from one test.

    It holds when ours, to the one decimal the claims are stated in, is at least ``paper``: a
    result that beats the claim holds, one below it does not; the value tolerance is for claims
    of a value only (:func:`value_within`). The reason is ``"at least 35.5 %: yes (46.2 %)"``,
    the number it shows the one judged, so it can never say otherwise than the verdict.
    """
    shown = f"{ours:.1f}"
    ok = float(shown) >= paper
    return holds(ok), f"at least {paper:g} {unit}: {'yes' if ok else 'no'} ({shown} {unit})"


def value_within(ours: float, paper: float, unit: str = "",
                 tolerance: float = VALUE_TOLERANCE) -> tuple[str, str]:
    """The verdict of a value claim and its reason, from one test (:func:`value_holds`).

    The reason is ``"within 20 % of 8.9 %: no (+41.0)"``: the rule, its answer, our value.
    """
    verdict = value_holds(ours, paper, tolerance)
    answer = "yes" if verdict == HOLDS else "no"
    return verdict, (f"within {100 * tolerance:g} % of {paper:g}{unit and ' ' + unit}: {answer} "
                     f"({ours:+.3g}{unit and ' ' + unit})")


def value_holds(ours: float, paper: float, tolerance: float = VALUE_TOLERANCE) -> str:
    """The verdict of a value claim: ours within ``tolerance`` [-, relative] of the paper's.

    Parameters
    ----------
    ours, paper : float
        Our measurement and the paper's number, in the same unit.
    tolerance : float
        Relative tolerance [-] (default :data:`~testbed.study.paper.VALUE_TOLERANCE`, 20 %).

    Returns
    -------
    str
        ``"holds"`` when ``|ours - paper| <= tolerance |paper|``, else ``"does not hold"``.

    """
    return holds(abs(ours - paper) <= tolerance * abs(paper))


def jsonable(value: Any, *, strict: bool = False) -> Any:
    """``default=`` of :func:`json.dumps`: numpy arrays and scalars as Python lists and numbers.

    Parameters
    ----------
    value : Any
        What :mod:`json` cannot write itself.
    strict : bool
        True: raise :class:`TypeError` for anything that is not array-like (the comparison's
        JSON); False: write it as ``str(value)`` (the report's files, e.g. paths).

    Returns
    -------
    Any
        ``value.tolist()`` (arrays, numpy scalars), ``value.item()``, or ``str(value)``.

    """
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if strict:
        raise TypeError(f"not JSON serializable: {type(value).__name__}")
    return str(value)



#: What the safety columns of a run table mean (the vocabulary of ``docs/formulation.md``).
SAFETY_NOTE = ("min h: the margin, h at the true obstacle [mm]; violation: min h < 0 (inside "
               "the safety ring); collision: min clearance < 0 (inside the obstacle)")
#: The metrics of ``python -m testbed run``'s table: key, column label, scale to its unit.
METRICS_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("rmse_m", "RMSE [mm]", 1e3),
    ("max_error_m", "max err [mm]", 1e3),
    ("settling_time_s", "settle [s]", 1.0),
    ("min_h_m", "min h [mm]", 1e3),
    ("min_clearance_m", "min clear [mm]", 1e3),
    ("safety_violation", "violation", 1.0),
    ("collision", "collision", 1.0),
    ("diverged", "diverged", 1.0),
    ("tv_u", "TV(u)", 1.0),
    ("cpu_ms_mean", "cpu mean [ms]", 1.0),
    ("cpu_ms_p95", "cpu p95 [ms]", 1.0),
    ("cpu_ms_max", "cpu max [ms]", 1.0),
)


def metrics_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of run metrics (:mod:`testbed.runner.metrics`), one row per run.

    Each row is named by its label, ``NAME@knob`` (the record's ``label``, else its
    ``controller``); each cell is :func:`number` of the metric at 4 significant digits in its
    column's unit; ``nan`` stays ``nan``. The safety columns are the vocabulary of
    :mod:`testbed.runner.safety`: min h is the margin, "violation" min h < 0, "collision" min
    clearance < 0 (:data:`SAFETY_NOTE`, printed under the table).
    """
    header = ["controller"] + [label for _, label, _ in METRICS_COLUMNS]
    body = [[str(r.get("label") or r["controller"])]
            + [_cell(r.get(k), s) for k, _, s in METRICS_COLUMNS] for r in rows]
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(line, widths, strict=True))
             for line in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _cell(value: Any, scale: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return number(value, scale, digits=4)


def duration(seconds: float) -> str:
    """A duration [s] as ``"42 s"``, ``"3 min 05 s"`` or ``"1 h 02 min"``."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def eta(done: int, total: int, elapsed_s: float, what: str = "point") -> str:
    """The overall progress of a long stage: ``"point 3 of 12, 1 min 10 s so far, ETA 4 min"``.

    The time left is the mean time per finished item [s] times the items left (a linear
    estimate; the items of a stage cost about the same).
    """
    left = (total - done) * elapsed_s / done if done else float("nan")
    tail = "" if not done or done >= total else f", ETA {duration(left)}"
    return f"{what} {done} of {total}, {duration(elapsed_s)} so far{tail}"


def countdown(total: int, write: Callable[[str], None], verb: str = "matching",
              what: str = "designs done:") -> Callable[[str], None]:
    """A progress callback for a stage of ``total`` items: each call starts the next item.

    It writes ``"matching NAME (designs done: 2 of 6, 3 min 10 s so far, ETA 6 min 20 s)"``
    through ``write`` (:func:`eta`: the overall time left of the stage).
    """
    start, done = time.perf_counter(), [0]

    def started(name: str) -> None:
        write(f"{verb} {name} ({eta(done[0], total, time.perf_counter() - start, what)})")
        done[0] += 1

    return started
