"""The decisive table and the answer in three sentences, from the matched study's data.

Numbers are written by :mod:`testbed.study.fmt`; every row states its interval, its runs and
whether the interval decided (``undecided``: after every block the interval still held p*, and
the estimate decided).
"""

from __future__ import annotations

from typing import Any

from testbed.study import fmt

_HEAD = ("| design | what it is | knob | matched [mm] | P(violation) [interval] | decided "
         "| runs (search) | RMSE [mm] | window RMSE [mm] | ratio to ideal |")


def _probability(row: dict[str, Any]) -> str:
    if row["controller"] == "ideal":
        return f"{row['exact_probability']:.2e} (exact)"
    point = row["search"]["point"]
    if point is None:
        return "none up to the range's end"
    e = point["estimate"]
    if e["upper"] != e["upper"]:  # nan: no interval of its own
        return f"< resolvable ({point['note']})"
    return f"{e['probability']:.2e} [{e['lower']:.2e}, {e['upper']:.2e}]"


def _pm(value: float | None, se: float | None) -> str:
    if value is None:
        return fmt.MISSING
    return f"{value * 1e3:.2f}" + ("" if se is None else f" +- {se * 1e3:.2f}")


def cells(row: dict[str, Any]) -> dict[str, str]:
    """One design's cells of the decisive table, by column key."""
    t, point = row["tracking"] or {}, row["search"].get("point")
    decided = ("exact" if row["controller"] == "ideal" else fmt.MISSING if point is None
               else "yes" if point["decided"] else "undecided")
    floor = " (floor)" if row["search"].get("at_floor") and row["controller"] != "ideal" else ""
    return {"controller": f"`{row['controller']}`", "role": row["role"], "knob": row["knob"],
            "matched": f"{fmt.number(row.get('margin_m'), 1e3, 4)}{floor}",
            "probability": _probability(row), "decided": decided,
            "runs": str(row["search"]["runs"]),
            "rmse": _pm(t.get("rmse_m"), t.get("rmse_se_m")),
            "window": _pm(t.get("window_rmse_m"), t.get("window_rmse_se_m")),
            "ratio": fmt.number(row.get("ratio_to_ideal"), 1.0, 3)}


KEYS = ("controller", "role", "knob", "matched", "probability", "decided", "runs", "rmse",
         "window", "ratio")


def decisive_table(data: dict[str, Any]) -> str:
    """The table: every design at its matched knob, the ideal first (Markdown, no newline)."""
    body = ["| " + " | ".join(cells(r)[k] for k in KEYS) + " |" for r in data["rows"]]
    return "\n".join([_HEAD, "|---" * len(KEYS) + "|", *body])


def _by_name(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {r["controller"]: r for r in data["rows"]}


def _ratio(rows: dict[str, dict[str, Any]], name: str) -> str:
    row = rows.get(name)
    if row is None or row.get("ratio_to_ideal") is None:
        return "no matched knob" if row is not None else "not run"
    return f"{row['ratio_to_ideal']:.2f}x"


def answer(data: dict[str, Any]) -> str:
    """The answer in three sentences, read from the table."""
    s, rows = data["settings"], _by_name(data)
    ideal = rows["ideal"]
    matched = [r for r in data["rows"][1:] if r.get("ratio_to_ideal") is not None]
    best = min(matched, key=lambda r: r["ratio_to_ideal"]) if matched else None
    first = (f"At a violation level of P(min h < 0) <= {s['p_star']:g} on "
             f"`{data['scenario']['name']}` ({100 * s['confidence']:g} % intervals by importance "
             f"sampling, blocks of {s['block_runs']} runs), the belief-aware ideal tracks at "
             f"{_pm(ideal['tracking']['rmse_m'], None)} mm RMSE with a margin of "
             f"{fmt.number(ideal['margin_m'], 1e3, 4)} mm.")
    second = (f"The strongest DSA-mu (`dsa_mu_task`) runs at {_ratio(rows, 'dsa_mu_task')} the "
              f"ideal's RMSE, the strongest cascade (`mu_cbf_aw`) at "
              f"{_ratio(rows, 'mu_cbf_aw')} and the projected reference (`mu_proj`) at "
              f"{_ratio(rows, 'mu_proj')}" + (
                  f"; the closest to the floor is `{best['controller']}` at "
                  f"{best['ratio_to_ideal']:.2f}x." if best else "."))
    third = (f"The paper's readings sit at {_ratio(rows, 'dsa_mu')} (`dsa_mu`), "
             f"{_ratio(rows, 'mu_cbf')} (`mu_cbf`) and {_ratio(rows, 'mpc')} (`mpc`) the "
             f"ideal, each at its own knob of equal violation probability.")
    return " ".join([first, second, third])


def markdown(data: dict[str, Any]) -> str:
    """``matched.md``: the answer, the table, and what it rests on (no final newline)."""
    s, seeds = data["settings"], data["seeds"]
    return "\n".join([
        f"# Matched safety at P(violation) <= {s['p_star']:g} on `{data['scenario']['name']}`",
        "", answer(data), "", decisive_table(data), "",
        "- **Violation:** min h < 0 at the true obstacle, or a failed run.",
        f"- **Matched knob:** the smallest value on a {s['resolution_m'] * 1e3:g} mm grid whose "
        f"estimated P is at most {s['p_star']:g}, by a sequential search (bracket, then bisect; "
        f"blocks of {s['block_runs']} runs, at most {s['max_blocks']} per value, a value stops "
        "once its interval decides). The ideal is matched by its exact P (quadrature).",
        f"- **Estimator:** importance sampling of the belief draw (cross-entropy mean shift on "
        f"{s['search_runs']} runs per iteration), on runs cut at {data['safety_window_s']:g} s, "
        "after the obstacle's pass (no tracking run had its min h later: checked below).",
        f"- **Seeds:** blocks b = 0, 1, ... use campaign seeds {seeds['blocks']}, the "
        f"cross-entropy search campaign seed {seeds['search']}, the tracking campaigns "
        f"({data['tracking_runs']} full-length runs) campaign seed {seeds['tracking']}, the same "
        "for every design and for the ideal.",
        "- **Ratio to the ideal:** mean RMSE over the ideal's mean RMSE on the same seeds.",
        "- **Runs with min h after the window:** "
        + ", ".join(f"`{r['controller']}` {r['tracking']['min_h_after_window']}"
                    for r in data["rows"][1:] if r["tracking"]) + ".",
        f"- **Code:** {data['code'].get('version', '')} "
        f"(sources sha256 {str(data['code'].get('source_sha256', ''))[:12]}).",
    ])
