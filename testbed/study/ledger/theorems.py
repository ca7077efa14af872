"""Claims of Sec. IV's theorems: Theorem 1's margin, Theorem 2's chattering, Corollary 1's bound.

Numbers come from ``r["theorems"]``, the data of
:func:`testbed.study.theorems.record.theorems_record`:

- **Theorem 1** (one line per design and regime): min h >= -eps_s w_max / sqrt(2 gamma_h) in
  physics, judged by :func:`testbed.study.theorems.verdict.margin_verdict` (the probability
  of going below -margin under its level, the falsifier's worst inside the theorem's box at or
  above -margin; "does not hold" says by how much);
- **Theorem 2** (one line per controller, the cascades included): the noise-free command over
  the obstacle window is chattering-free
  (:attr:`testbed.study.theorems.chattering.ChatterMeasure.chattering_free`);
- **Corollary 1** (one line per design): the response to the disturbance alone is within the
  L1 (peak-to-peak) bound of the design's closed loop, per joint and at the end-effector.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Entry, Measured, MissingInput, entry, judge
from testbed.study.theorems.chattering import CUTOFF_HZ, MAX_HF_FRACTION, MAX_REVERSALS
from testbed.study.theorems.verdict import margin_verdict

SOURCE_T1 = "Sec. IV, Theorem 1 (Corollary 1, 2)"
SOURCE_T2 = "Sec. IV, Theorem 2 (noise-free, obstacle window)"
SOURCE_C1 = "Sec. IV, Corollary 1 (4)"
#: The cascades, of which the paper says the opposite of Theorem 2 (Fig. 9: chatter risk).
CASCADES = ("mu_cbf", "mu_cbf_aw", "mu_cbf_bc", "pd_cbf", "ctc_hocbf")


def _record(r: Comparison, part: str) -> Any:
    data = (r.get("theorems") or {}).get(part)
    if not data:
        raise MissingInput(f"no {part} check of the theorems in this comparison")
    return data


def _missing(claim: str, source: str, reason: str) -> list[Entry]:
    return [entry(claim, source, fmt.MISSING, fmt.MISSING, fmt.NOT_COMPARABLE, reason)]


def margin_holds(r: Comparison) -> list[Entry]:
    """Bound: Theorem 1's margin holds in physics, per design and regime."""
    claim = "Theorem 1's margin holds in physics"
    try:
        rows = _record(r, "margin")
    except MissingInput as exc:
        return _missing(claim, SOURCE_T1, str(exc))
    names = {"controllers": [row["design"] for row in rows]}
    out = []
    for row in rows:
        def measure(row: Mapping[str, Any] = row) -> Measured:
            m = row["margin"]
            v = margin_verdict(m["margin_m"], monte_carlo=row.get("monte_carlo"),
                               estimate=row.get("estimate"),
                               falsified_inside_m=row.get("falsified_inside_m"),
                               falsified_outside_m=row.get("falsified_outside_m"),
                               premise=bool(m["premise"]), level=row["level"])
            by = "" if v.by_m is None else f", by {fmt.mm(v.by_m)}"
            return (f"margin {fmt.mm(m['margin_m'])} (eps_s {m['eps_s']:.3g} m/s, w_max "
                    f"{m['w_max']:.3g}, gamma_h {m['gamma_h_per_s']:g} 1/s, mu "
                    f"{m['mu_peak']:.3f}){by}", v.verdict, v.reason)
        out.append(judge(names, (row["design"],), f"{claim} [{row['design']}, {row['regime']}]",
                         SOURCE_T1, "h >= -eps_s w_max / sqrt(2 gamma_h)", measure))
    return out


def _paper_t2(name: str) -> str:
    if name in CASCADES:
        return "chatter risk (Fig. 9)"
    return "chattering-free" if "dsa_mu" in name else "not claimed"


def chattering_free(r: Comparison) -> list[Entry]:
    """Bound: Theorem 2, each controller's noise-free window command is chattering-free."""
    claim = "Theorem 2: the command is chattering-free"
    try:
        data = _record(r, "chattering")
    except MissingInput as exc:
        return _missing(claim, SOURCE_T2, str(exc))
    names = {"controllers": list(data["rows"])}
    out = []
    for name, row in data["rows"].items():
        def measure(row: Mapping[str, Any] = row) -> Measured:
            m = row.get("measure")
            if m is None:
                raise MissingInput("the noise-free run has no obstacle window")
            knob = "default knob" if row.get("margin_m") is None else \
                f"knob {fmt.mm(row['margin_m'])}"
            return (f"reversals {tuple(m['reversals'])}, switches {tuple(m['switches'])} "
                    f"(|du/dt| > {m['rate_threshold']:g} {m['rate_unit']}); power above "
                    f"{m['cutoff_hz']:g} Hz {100 * m['hf_fraction']:.3g} %",
                    fmt.holds(bool(m["chattering_free"])),
                    f"bound: at most {MAX_REVERSALS} reversals per joint and at most "
                    f"{100 * MAX_HF_FRACTION:g} % of the power above {CUTOFF_HZ:g} Hz; "
                    f"{knob}, {m['samples']} steps")
        out.append(judge(names, (name,), f"{claim} [{name}]", SOURCE_T2, _paper_t2(name),
                         measure))
    return out


def error_within_bound(r: Comparison) -> list[Entry]:
    """Bound: Corollary 1, the disturbance's error within the closed loop's L1 bound."""
    claim = "Corollary 1: e within its L_inf bound"
    try:
        rows = _record(r, "tracking")
    except MissingInput as exc:
        return _missing(claim, SOURCE_C1, str(exc))
    names = {"controllers": [row["design"] for row in rows]}
    out = []
    for row in rows:
        def measure(row: Mapping[str, Any] = row) -> Measured:
            b, m = row["bound"], row["measured"]
            joints = zip(m["joint_rad"], b["joint_bound_rad"], strict=True)
            inside = all(x <= y for x, y in joints) and \
                m["end_effector_m"] <= b["end_effector_bound_m"]
            ours = ", ".join(f"{1e3 * x:.3g}/{1e3 * y:.3g}"
                             for x, y in zip(m["joint_rad"], b["joint_bound_rad"], strict=True))
            return (f"joints {ours} mrad (measured/bound); end-effector "
                    f"{fmt.mm(m['end_effector_m'])} / {fmt.mm(b['end_effector_bound_m'])}",
                    fmt.holds(inside),
                    f"the response to the disturbance alone on {m['scenario']} (nominal "
                    f"masses, noise-free) against the L1 norm of the nominal closed loop")
        out.append(judge(names, (row["design"],), f"{claim} [{row['design']}]", SOURCE_C1,
                         "e in L_inf", measure))
    return out


#: The claim families of this module, in the ledger's order.
CLAIMS = (margin_holds, chattering_free, error_within_bound)


def theorem_lines(record: Mapping[str, Any]) -> list[Entry]:
    """Every line of this module from a :func:`~testbed.study.theorems.record.theorems_record`."""
    r = {"theorems": record}
    return [e for claims in CLAIMS for e in claims(r)]
