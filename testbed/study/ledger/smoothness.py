"""Claims on command smoothness (Fig. 9), on noise-free runs over the obstacle window.

Numbers come from ``r["smoothness"]["rows"]`` (:func:`testbed.study.compare.smoothness.smoothness`):
per controller, on the scenario's noise-free variant, TV(u) over the obstacle window and the
largest command step there [rad/s], each safety-aware design at its matched knob value. A whole
noisy run's TV(u) would measure sensor-noise amplification instead. Each line says which pair
it compares: the paper's readings (``dsa_mu`` vs ``mu_cbf``) and the strongest ones
(``dsa_mu_task`` vs ``mu_cbf_aw``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Entry, Measured, MissingInput, judge

SOURCE = "Sec. V, Fig. 9 (noise-free, obstacle window)"
#: (DSA-mu realization, cascade) pairs of the smoothness comparison.
PAIRS = (("dsa_mu", "mu_cbf"), ("dsa_mu_task", "mu_cbf_aw"))


def _row(r: Comparison, name: str) -> Mapping[str, Any]:
    data = r.get("smoothness")
    if data is None:
        raise MissingInput("no noise-free smoothness runs in this comparison")
    row = data["rows"].get(name)
    if row is None:
        raise MissingInput(f"no noise-free run of {name}")
    if row["tv_u_window"] is None:
        raise MissingInput(f"the noise-free run of {name} has no obstacle window")
    return row


def _names(r: Comparison) -> dict[str, list[str]]:
    return {"controllers": list((r.get("smoothness") or {}).get("rows", {}))}


def _knob(row: Mapping[str, Any]) -> str:
    return "default knob" if row["margin_m"] is None else f"knob {fmt.mm(row['margin_m'])}"


def smoother_than_cbf(r: Comparison) -> list[Entry]:
    """Ordering: each DSA-mu's window TV(u) and largest step [rad/s] below its cascade's."""
    out = []
    for dsa, cascade in PAIRS:
        def measure(dsa: str = dsa, cascade: str = cascade) -> Measured:
            a, b = _row(r, dsa), _row(r, cascade)
            return (f"TV(u) {a['tv_u_window']:.3f} vs {b['tv_u_window']:.3f} rad/s; max step "
                    f"{a['du_max_window']:.4f} vs {b['du_max_window']:.4f} rad/s",
                    fmt.holds(a["tv_u_window"] < b["tv_u_window"]
                              and a["du_max_window"] < b["du_max_window"]),
                    f"{dsa} at {_knob(a)}, {cascade} at {_knob(b)}")
        out.append(judge(_names(r), (dsa, cascade), f"DSA-mu commands are smoother than "
                         f"mu-CBF's (no chattering) [{dsa} vs {cascade}]", SOURCE,
                         "qualitative", measure))
    return out


def cbf_chatter(r: Comparison) -> list[Entry]:
    """Bound: a cascade raises mu's window TV(u) by > 10 % or its largest step 2x."""
    out = []
    for cascade in ("mu_cbf", "mu_cbf_aw"):
        def measure(cascade: str = cascade) -> Measured:
            a, b = _row(r, "mu"), _row(r, cascade)
            tv_x = b["tv_u_window"] / a["tv_u_window"] if a["tv_u_window"] > 0 else float("inf")
            du_x = (b["du_max_window"] / a["du_max_window"] if a["du_max_window"] > 0
                    else float("inf"))
            return (f"TV(u) mu {a['tv_u_window']:.3f} -> {cascade} {b['tv_u_window']:.3f} "
                    f"rad/s; max step {a['du_max_window']:.4f} -> {b['du_max_window']:.4f} "
                    "rad/s", fmt.holds(tv_x > 1.1 or du_x > 2),
                    f"TV(u) x{tv_x:.2f} (bound > 1.1), max step x{du_x:.2f} (bound > 2); "
                    f"{cascade} at {_knob(b)}")
        out.append(judge(_names(r), ("mu", cascade), f"the cascaded CBF-QP filter adds steep "
                         f"corrections / chatter [{cascade}]", SOURCE, "qualitative", measure))
    return out
