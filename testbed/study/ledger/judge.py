"""One ledger entry, and the two rules that make a claim "not comparable" before it is judged.

A claim *needs* controllers; when one is not in the study its entry says so. A claim's
*measurement* reads the comparison dict and returns (ours, verdict, reason); when it fails on a
missing number (None, a missing key) the entry says "missing measurement" instead.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

from testbed.study.fmt import MISSING, NOT_COMPARABLE

#: One row of the ledger: claim, source, paper, ours, verdict, reason (all text).
Entry = dict[str, str]
#: What a claim's measurement returns: (ours, verdict, reason).
Measured = tuple[str, str, str]
#: The comparison dict of :func:`testbed.study.compare.run_study` (``r``).
Comparison = Mapping[str, Any]
#: A claim family: the comparison dict -> its ledger entries.
Claims = Callable[[Comparison], list[Entry]]


def entry(claim: str, source: str, paper: str, ours: str, verdict: str, reason: str = ""
          ) -> Entry:
    """One ledger row (the keys of :data:`Entry`, in the ledger's column order)."""
    return {"claim": claim, "source": source, "paper": paper, "ours": ours, "verdict": verdict,
            "reason": reason}


def judge(r: Comparison, needs: tuple[str, ...], claim: str, source: str, paper: str,
          measure: Callable[[], Measured]) -> Entry:
    """The entry of one claim: measured, or "not comparable" by the module's two rules.

    Parameters
    ----------
    r : Comparison
        The comparison dict (``controllers`` lists the controllers of the study).
    needs : tuple of str
        Controllers the claim is about; all must be in ``r["controllers"]``.
    claim, source, paper : str
        The claim, where the paper makes it, the paper's number (text).
    measure : callable
        () -> (ours, verdict, reason); a TypeError, KeyError or ValueError is read as a
        missing measurement (a None where a number should be).

    Returns
    -------
    Entry
        The ledger row.

    """
    have = set(r["controllers"])
    if not set(needs) <= have:
        missing = ", ".join(sorted(set(needs) - have))
        return entry(claim, source, paper, MISSING, NOT_COMPARABLE,
                     f"{missing} not in this study")
    try:
        ours, verdict, reason = measure()
    except (TypeError, KeyError, ValueError) as exc:  # a measurement is missing (None)
        ours, verdict, reason = MISSING, NOT_COMPARABLE, f"missing measurement ({exc})"
    return entry(claim, source, paper, ours, verdict, reason)


def claim(needs: tuple[str, ...], text: str, source: str, paper: str
          ) -> Callable[[Callable[[Comparison], Measured]], Claims]:
    """Decorator: a measurement ``(r) -> (ours, verdict, reason)`` becomes a one-entry claim.

    Parameters
    ----------
    needs : tuple of str
        Controllers the claim is about (see :func:`judge`).
    text, source, paper : str
        The claim, where the paper makes it, the paper's number (text).

    Returns
    -------
    callable
        Turns ``measure`` into ``(r) -> [entry]``, judged by :func:`judge`; the measurement
        itself stays reachable as ``__wrapped__``.

    """
    def wrap(measure: Callable[[Comparison], Measured]) -> Claims:
        def claims(r: Comparison) -> list[Entry]:
            return [judge(r, needs, text, source, paper, lambda: measure(r))]

        functools.update_wrapper(claims, measure, assigned=("__module__", "__name__",
                                                             "__qualname__", "__doc__"))
        return claims

    return wrap
