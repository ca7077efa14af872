"""``index.html`` and ``README.md`` of a report, from its plain-data context.

The renderer links a figure, video or file only if it exists under the report directory, so a
copy without videos (and without SVGs) renders without dead links. The HTML is plain: inline
CSS, no scripts, every text escaped. Each ``_section`` function returns the section's HTML
lines and Markdown lines.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from testbed.study.fmt import DOES_NOT_HOLD, HOLDS, TIE
from testbed.study.report.layout import LINKED

#: The tables of the context, in the order the report shows them.
TABLE_ORDER = ("matched", "ledger", "table2", "table3", "table4", "regime_map", "table5",
               "falsification", "table5_paper", "success_sensitivity", "scenarios")
_CSS = """
body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.4}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.85em}
th,td{border:1px solid #bbb;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#eee}tr:nth-child(even) td{background:#fafafa}
figure{margin:1em 0}figure img,video{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.9em;color:#444}pre{background:#f6f6f6;padding:.6em;overflow-x:auto;
font-size:.8em}.note{color:#555;font-size:.9em}.holds{color:#060}.nothold{color:#a00}.tie{color:#850}
"""
_VERDICT_CLASS = {HOLDS: ' class="holds"', DOES_NOT_HOLD: ' class="nothold"', TIE: ' class="tie"'}
Lines = tuple[list[str], list[str]]
#: The figure that opens the report, right before the matched-safety table.
LEAD_FIGURE = "matched_safety"


def _e(text: Any) -> str:
    """``text`` escaped for HTML (quotes included)."""
    return html.escape(str(text), quote=True)


def _md_cell(text: Any) -> str:
    """``text`` as one Markdown table cell (pipes escaped, on one line)."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _html_table(t: Mapping[str, Any]) -> str:
    """An HTML table; verdict cells get the class ``holds``, ``nothold`` or ``tie``."""
    head = "".join(f"<th>{_e(h)}</th>" for h in t["headers"])
    body = ["<tr>" + "".join(f"<td{_VERDICT_CLASS.get(str(c), '')}>{_e(c)}</td>" for c in row)
            + "</tr>" for row in t["rows"]]
    return (f'<table id="{_e(t["id"])}"><thead><tr>{head}</tr></thead><tbody>'
            + "".join(body) + "</tbody></table>")


def _md_table(t: Mapping[str, Any]) -> list[str]:
    """A Markdown table."""
    lines = ["| " + " | ".join(_md_cell(h) for h in t["headers"]) + " |",
             "|" + "---|" * len(t["headers"])]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in t["rows"]]
    return lines


def _present(out: Path, rel: str | None) -> bool:
    """Whether ``rel`` names a file under the report directory ``out``."""
    return bool(rel) and (out / str(rel)).is_file()


def _intro(c: Mapping[str, Any], out: Path) -> Lines:
    """Title, the command and notes (quick mode, reference copy), links to present files."""
    h = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
         f"<title>{_e(c['title'])}</title><style>{_CSS}</style></head><body>",
         f"<h1>{_e(c['title'])}</h1>"]
    m = [f"# {c['title']}", ""]
    if c.get("answer"):
        h.append(f'<p class="answer"><strong>The answer.</strong> {_e(c["answer"])}</p>')
        m += [f"**The answer.** {c['answer']}", ""]
    notes = [f"Scenario {c['scenario_name']}, controllers {', '.join(c['controllers'])}; "
             f"Monte Carlo {c['runs']} runs per controller; generated {c['generated_utc']} UTC "
             f"by `{c['command']}`."]
    if c["quick"]:
        notes.append("QUICK MODE: shortened runs and small videos, for tests; the numbers are "
                     "not the study's.")
    if c.get("reference_note"):
        notes.append(c["reference_note"])
    for note in notes:
        h.append(f'<p class="note">{_e(note)}</p>')
        m += [note, ""]
    links = [(p, label) for p, label in LINKED if _present(out, p)]
    if links:
        h.append("<p>Files: " + ", ".join(f'<a href="{_e(p)}">{_e(label)}</a>'
                                          for p, label in links) + "</p>")
        m += ["Files: " + ", ".join(f"[{label}]({p})" for p, label in links), ""]
    return h, m


def _tables(c: Mapping[str, Any], ids: tuple[str, ...] = TABLE_ORDER) -> Lines:
    """The context's tables of ``ids`` in that order, each with its title and note."""
    by_id = {t["id"]: t for t in c["tables"]}
    h: list[str] = []
    m: list[str] = []
    for t in (by_id[tid] for tid in ids if tid in by_id):
        h.append(f"<h2>{_e(t['title'])}</h2>")
        m += [f"## {t['title']}", ""]
        if t.get("note"):
            h.append(f'<p class="note">{_e(t["note"])}</p>')
            m += [t["note"], ""]
        h.append(_html_table(t))
        m += _md_table(t) + [""]
    return h, m


def _figures(c: Mapping[str, Any], out: Path, lead: bool = False) -> Lines:
    """Every figure whose PNG is present (and a link to its SVG if that is).

    ``lead``: only the matched study's figure, which opens the report (the rest: every other one).
    """
    h, m = (["<h2>Figures</h2>"], ["## Figures", ""]) if not lead else ([], [])
    for f in c["figures"]:
        if not _present(out, f["png"]) or (f["name"] == LEAD_FIGURE) != lead:
            continue
        svg = f' (<a href="{_e(f["svg"])}">SVG</a>)' if _present(out, f["svg"]) else ""
        h.append(f'<figure id="{_e(f["name"])}"><img src="{_e(f["png"])}" alt="{_e(f["title"])}">'
                 f"<figcaption>{_e(f['title'])}{svg}</figcaption></figure>")
        m += [f"### {f['title']}", "", f"![{f['name']}]({f['png']})", ""]
    return h, m


def _videos(c: Mapping[str, Any], out: Path) -> Lines:
    """Every video present (frames, size [px], rate [1/s]); a note on those left out."""
    h, m = ["<h2>Videos</h2>"], ["## Videos", ""]
    missing = []
    for v in c["videos"]:
        label = (f"{v['name']}: {v['n_frames']} frames, {v['width']} x {v['height']} px, "
                 f"{v['fps']:g} frames/s")
        if _present(out, v["path"]):
            h.append(f'<figure><video controls preload="metadata" src="{_e(v["path"])}">'
                     f"</video><figcaption>{_e(label)} "
                     f'(<a href="{_e(v["path"])}">mp4</a>)</figcaption></figure>')
            m += [f"- [{label}]({v['path']})"]
        else:
            missing.append(v["path"])
    if missing:
        text = ("Videos are not part of this copy (" + ", ".join(missing) + "); run `python -m "
                "testbed reproduce --out report/` to make them.")
        h.append(f'<p class="note">{_e(text)}</p>')
        m += [text]
    m.append("")
    return h, m


def _scenario_and_formulation(c: Mapping[str, Any], out: Path) -> Lines:
    """The scenario as JSON, the formulation's section headings (and its full text)."""
    sc = json.dumps(c["scenario"], indent=1)
    h = ["<h2>Scenario definition</h2>", f"<pre>{_e(sc)}</pre>", "<h2>Formulation summary</h2>"]
    m = ["## Scenario definition", "", "```json", sc, "```", "", "## Formulation summary", ""]
    form = c["formulation"]
    link = _present(out, "formulation.md")
    lead = ("Our reading of the paper, its equations and every departure: "
            + ("formulation.md (a copy of docs/formulation.md)" if link else
               "docs/formulation.md") + ". Sections:")
    h.append(f"<p>{_e(lead)}</p><ul>" + "".join(f"<li>{_e(s)}</li>" for s in form["headings"])
             + "</ul>")
    if form["text"]:
        h.append(f"<details><summary>Full text</summary><pre>{_e(form['text'])}</pre></details>")
    m += [lead.replace("formulation.md (a copy", "[formulation.md](formulation.md) (a copy"), ""]
    m += [f"- {s}" for s in form["headings"]] + [""]
    return h, m


def _provenance(c: Mapping[str, Any]) -> Lines:
    """Wall time of each stage [s], dependency versions, the machine."""
    h: list[str] = []
    m: list[str] = []
    for title, key, head in (("Wall time of each stage", "stages_s", ("stage", "wall time [s]")),
                             ("Dependency versions", "versions", ("package", "version")),
                             ("Machine", "machine", ("item", "value"))):
        rows = [[k, f"{v:.1f}" if isinstance(v, float) else str(v)]
                for k, v in c[key].items()]
        t = {"id": key, "headers": head, "rows": rows}
        h += [f"<h2>{_e(title)}</h2>", _html_table(t)]
        m += [f"## {title}", "", *_md_table(t), ""]
    return h, m


def render_report(context: Mapping[str, Any], out: str | Path) -> None:
    """Write ``index.html`` and ``README.md`` under ``out`` from ``context``.

    Parameters
    ----------
    context : Mapping
        The plain-data context of :func:`~testbed.study.report.context.build_context` (or
        ``report.json``).
    out : str or Path
        The report directory; figures, videos and files are linked only if present there.

    """
    out = Path(out)
    lead, rest = TABLE_ORDER[:1], TABLE_ORDER[1:]  # the decisive table, then its figure
    sections = (_intro(context, out), _tables(context, lead), _figures(context, out, lead=True),
                _tables(context, rest),
                _figures(context, out),
                _videos(context, out), _scenario_and_formulation(context, out),
                _provenance(context))
    h = [line for section, _ in sections for line in section] + ["</body></html>"]
    m = [line for _, section in sections for line in section]
    (out / "index.html").write_text("\n".join(h) + "\n")
    (out / "README.md").write_text("\n".join(m) + "\n")
