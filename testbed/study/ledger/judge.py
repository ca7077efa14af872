"""One ledger entry, the two rules that make a claim "not comparable", and claims of parts.

A claim *needs* controllers; when one is not in the study its entry says so. A claim's
*measurement* reads the comparison dict (through :mod:`~testbed.study.ledger.inputs`) and
returns (ours, verdict, reason); when a number it needs is missing it raises
:class:`MissingInput`, and the entry is "not comparable" with the message that names the
number. Any other exception is a bug and propagates.

A claim made of parts (values against the paper's, an ordering) is judged by :func:`all_of`:
it does not hold when one part does not, is not comparable when a part cannot be judged and
none fails, and holds when every part holds; the reason lists each part's verdict.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from testbed.errors import TestbedError
from testbed.study.fmt import DOES_NOT_HOLD, HOLDS, MISSING, NOT_COMPARABLE, TIE

#: One row of the ledger: claim, source, paper, ours, verdict, reason (all text).
Entry = dict[str, str]
#: What a claim's measurement returns: (ours, verdict, reason).
Measured = tuple[str, str, str]
#: The comparison dict of :func:`testbed.study.compare.study.run_study` (``r``).
Comparison = Mapping[str, Any]
#: A claim family: the comparison dict -> its ledger entries.
Claims = Callable[[Comparison], list[Entry]]
#: One part of a claim: (what it is, its verdict).
Part = tuple[str, str]


class MissingInput(TestbedError):
    """A number a claim needs is not in the comparison; the message names it."""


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
        () -> (ours, verdict, reason); it raises :class:`MissingInput` when a number it
        needs is missing (every other exception propagates).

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
    except MissingInput as exc:  # only a named missing input; a bug raises
        ours, verdict, reason = MISSING, NOT_COMPARABLE, str(exc)
    return entry(claim, source, paper, ours, verdict, reason)


def all_of(parts: Sequence[Part]) -> tuple[str, str]:
    """The verdict of a claim made of parts, and a reason that gives each part's verdict.

    Parameters
    ----------
    parts : sequence of (str, str)
        (what the part is, e.g. ``"mu 0.085 vs 0.91"``, its verdict).

    Returns
    -------
    (str, str)
        "does not hold" when a part does not hold, else "not comparable" when a part is not
        comparable, else "tie" when a part is a tie, else "holds"; and
        ``"label: verdict; ..."``.

    """
    verdicts = {v for _, v in parts}
    verdict = (DOES_NOT_HOLD if DOES_NOT_HOLD in verdicts else
               NOT_COMPARABLE if NOT_COMPARABLE in verdicts else
               TIE if TIE in verdicts else HOLDS)
    return verdict, "; ".join(f"{label}: {v}" for label, v in parts)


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
