"""Theorem 1 against physics: the margin beside min h's Monte Carlo, rare-event and worst case.

The theorem says h(t) >= -margin for *every* plant of its uncertainty set and every admissible
input. The box it assumes is what the mu certificate covers (docs/theorems.md): the link
masses and inertias (inside the cover W_I), the disturbance and the sensor noise (inside the
w-ball that sizes the margin). The obstacle belief error is outside it: no SAGP has an input
for it. A verdict therefore uses:

- the **falsifier's worst inside the box** (a search with the belief error held at 0): a single
  min h < -margin there contradicts the theorem;
- the **probability** P(min h < -margin) on a scenario, at a stated level: from Monte Carlo rows
  (Clopper-Pearson on the exceedances) and/or a rare-event estimate of P(min h < 0)
  (:mod:`testbed.study.frontier.rare`; the event min h < -margin is inside min h < 0, so its
  upper bound bounds ours from above).

"holds" when the upper bound is below the level and the worst inside the box is >= -margin;
"does not hold, by X" when the worst inside the box is below -margin (X its distance below), or
the exceedance rate's lower bound is above the level (X: how far the level-quantile of min h is
below -margin); otherwise "not comparable" (a missing input, or an interval that straddles the
level), with the reason. Failed runs count as exceedances, as everywhere in the study.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from testbed.study import fmt
from testbed.study.frontier.rare import DEFAULT_LEVEL, as_min_h, clopper_pearson

#: The probability level P(min h < -margin) must be shown below, and the confidence of that.
PROBABILITY_LEVEL = 1e-3
CONFIDENCE = DEFAULT_LEVEL


def exceedance_summary(min_h: Sequence[float | None], margin_m: float,
                       level: float = PROBABILITY_LEVEL, confidence: float = CONFIDENCE
                       ) -> dict[str, Any]:
    """Monte Carlo rows' min h [m] against -margin: counts, interval, worst and level-quantile.

    Returns
    -------
    dict
        ``runs``, ``exceedances`` (min h < -margin, failed runs included), ``lower``, ``upper``
        (Clopper-Pearson at ``confidence``), ``worst_m``, ``quantile_m`` (min h's ``level``
        quantile, the run at or below it: -inf for a failed run), ``level``, ``confidence``.

    """
    h = as_min_h(min_h)
    k, n = int(np.count_nonzero(h < -margin_m)), int(h.size)
    lo, hi = clopper_pearson(k, n, confidence)
    return {"runs": n, "exceedances": k, "lower": lo, "upper": hi,
            "worst_m": float(h.min()), "quantile_m": float(np.quantile(h, level, method="lower")),
            "level": level, "confidence": confidence}


@dataclass(frozen=True)
class MarginVerdict:
    """The verdict of Theorem 1's margin for one design on one scenario (plain data)."""

    margin_m: float
    verdict: str
    by_m: float | None
    reason: str
    upper: float | None
    level: float

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return asdict(self)


def _upper(mc: Mapping[str, Any] | None, estimate: Mapping[str, Any] | None
           ) -> tuple[float | None, list[str]]:
    """The smallest valid upper bound of P(min h < -margin), and what each source said."""
    uppers, said = [], []
    if mc is not None:
        uppers.append(float(mc["upper"]))
        said.append(f"Monte Carlo {mc['exceedances']} of {mc['runs']} below -margin "
                    f"(upper {mc['upper']:.2g})")
    if estimate is not None and estimate.get("upper") is not None \
            and math.isfinite(float(estimate["upper"])):
        uppers.append(float(estimate["upper"]))
        said.append(f"P(min h < 0) {estimate['probability']:.2g} <= {estimate['upper']:.2g} "
                    f"({estimate.get('method', '?')}, {estimate.get('runs', '?')} runs)")
    return (min(uppers) if uppers else None), said


def margin_verdict(margin_m: float, *, monte_carlo: Mapping[str, Any] | None = None,
                   estimate: Mapping[str, Any] | None = None,
                   falsified_inside_m: float | None = None,
                   falsified_outside_m: float | None = None, premise: bool = True,
                   level: float = PROBABILITY_LEVEL) -> MarginVerdict:
    """Theorem 1's verdict from the margin and the physics (rules: module docstring).

    Parameters
    ----------
    margin_m : float
        The practical margin [m] (:func:`~testbed.study.theorems.margin.theorem1_margin`).
    monte_carlo : Mapping, optional
        :func:`exceedance_summary` of a campaign's rows.
    estimate : Mapping, optional
        A :class:`~testbed.study.frontier.rare.ViolationEstimate` as data (P(min h < 0)).
    falsified_inside_m, falsified_outside_m : float, optional
        The falsifier's worst min h [m] with the belief error held at 0 (inside the box) and
        with it searched (outside; reported, not judged).
    premise : bool
        Whether the design's mu < 1 (else the theorem says nothing; the verdict still says
        whether physics is inside the margin, and the reason says the premise fails).
    level : float
        The probability level.

    """
    upper, said = _upper(monte_carlo, estimate)
    if falsified_inside_m is not None:
        said.append(f"worst inside the box {fmt.mm(falsified_inside_m)}")
    if falsified_outside_m is not None:
        said.append(f"worst with the belief error (outside the box) {fmt.mm(falsified_outside_m)}")
    if not premise:
        said.append("premise fails: mu >= 1, the theorem claims nothing")
    by = None
    if falsified_inside_m is not None and falsified_inside_m < -margin_m:
        by = -margin_m - falsified_inside_m
    if monte_carlo is not None and monte_carlo["lower"] > level:
        by = max(by or 0.0, -margin_m - float(monte_carlo["quantile_m"]))
        said.append(f"exceedance rate above {level:g} at {monte_carlo['confidence']:.0%}")
    if by is not None:
        verdict = fmt.DOES_NOT_HOLD
    elif upper is not None and upper < level and falsified_inside_m is not None:
        verdict = fmt.HOLDS
    else:
        verdict = fmt.NOT_COMPARABLE
        said.append("no falsification inside the box" if falsified_inside_m is None else
                    "no probability estimate" if upper is None else
                    f"undecided: upper bound {upper:.2g} not below {level:g}")
    return MarginVerdict(margin_m=margin_m, verdict=verdict, by_m=by,
                         reason="; ".join(said), upper=upper, level=level)
