"""The report's falsification section: per controller, the worst min h found beside Monte Carlo.

:func:`falsification_table` renders the stored searches (``falsify.json``) as a report table;
:func:`falsification_section` and :func:`falsification_html` write it as Markdown and HTML.
Numbers are written by :mod:`testbed.study.fmt` (lengths in mm).
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

from testbed.study import fmt

_HEADER = ["controller", "worst min h found [mm]", "simulations", "Monte Carlo min h [mm]",
           "runs", "campaign min h [mm]", "certificate"]
_TITLE = "Falsification: the worst case in the uncertainty box"
_NOTE = ("The worst min h the search found (CMA-ES over link mass/inertia scales, obstacle "
         "belief error, disturbance scale and phases; noise seed held fixed), beside the minimum "
         "of a Monte Carlo with the same number of simulations, and of a longer campaign where "
         "given. Certificate: whether the worst case is consistent with the certified design's "
         "mu < 1 (docs/falsification.md).")


def falsification_table(results: Sequence[Mapping[str, Any]],
                        campaign_min: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The section as a report table: ``id``, ``title``, ``note``, ``headers``, ``rows``.

    Parameters
    ----------
    results : sequence of Mapping
        ``falsify.json`` contents, one per controller (objective ``min_h``).
    campaign_min : Mapping, optional
        A longer campaign's minimum min h per controller [m].

    """
    rows = []
    for r in results:
        mc = r.get("monte_carlo") or {}
        ext = (campaign_min or {}).get(r["controller"])
        rows.append([r["controller"], fmt.number(r["worst"]["objective"], 1e3, 4),
                     str(r["simulations"]["search"]),
                     fmt.number(mc.get("worst_objective"), 1e3, 4), str(mc.get("runs", "-")),
                     "-" if ext is None else fmt.number(ext, 1e3, 4),
                     "-" if not r.get("mu") else r["mu"]["verdict"]["note"].split(":")[0]])
    return {"id": "falsification", "title": _TITLE, "note": _NOTE, "headers": list(_HEADER),
            "rows": rows}


def falsification_section(results: Sequence[Mapping[str, Any]],
                          campaign_min: Mapping[str, float] | None = None) -> str:
    """Markdown: per controller, the worst min h found beside the Monte Carlo minimum."""
    t = falsification_table(results, campaign_min)
    lines = [f"## {t['title']}", "", t["note"], "", "| " + " | ".join(t["headers"]) + " |",
             "|" + "---|" * len(t["headers"])]
    lines += ["| " + " | ".join(row) + " |" for row in t["rows"]]
    return "\n".join(lines) + "\n"


def falsification_html(results: Sequence[Mapping[str, Any]],
                       campaign_min: Mapping[str, float] | None = None) -> str:
    """The same section as an HTML fragment (a heading, the note and a table)."""
    t = falsification_table(results, campaign_min)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t["headers"])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                   for row in t["rows"])
    return (f"<h2>{html.escape(t['title'])}</h2>\n<p>{html.escape(t['note'])}</p>\n"
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>\n")
