"""A reference copy of a report: no videos, no SVGs, rendered again (``export`` command).

``python -m testbed.study.report export SRC DST [--note TEXT]`` copies the report in ``SRC``
(figure PNGs, tables, JSON) to ``DST`` and renders it there, e.g. into
``docs/reference-report/``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from testbed.errors import ReportError, TestbedError
from testbed.study.report.layout import CONTEXT, EXPORTED
from testbed.study.report.render import render_report

#: The program name of :func:`main`.
PROG = "python -m testbed.study.report"


def export_reference(src: str | Path, dst: str | Path, note: str | None = None) -> list[Path]:
    """Copy a report without videos or SVGs (figure PNGs, tables, JSON) and render it again.

    Parameters
    ----------
    src : str or Path
        A report directory (it holds ``report.json``).
    dst : str or Path
        Where the copy goes (created as needed).
    note : str or None
        The note on the copy shown under the title; None: a default one.

    Returns
    -------
    list of Path
        The files written under ``dst``.

    Raises
    ------
    ReportError
        ``src`` holds no ``report.json``.

    """
    src, dst = Path(src), Path(dst)
    if not (src / CONTEXT).is_file():
        raise ReportError(f"{src} holds no {CONTEXT}; run `python -m testbed reproduce --out "
                          f"{src}` first")
    context = json.loads((src / CONTEXT).read_text())
    copied = []
    wanted = list(EXPORTED) + [f["png"] for f in context["figures"]]
    for rel in wanted:
        if (src / rel).is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / rel, dst / rel)
            copied.append(dst / rel)
    context["command"] = re.sub(r"--out \S+", "--out report/", context["command"])
    context["reference_note"] = note or (
        "Reference copy: figure PNGs and tables only; the videos and SVGs are left out of git. "
        "Run the command above to make the full report.")
    (dst / CONTEXT).write_text(json.dumps(context, indent=1) + "\n")
    render_report(context, dst)
    return copied + [dst / "index.html", dst / "README.md"]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m testbed.study.report export SRC DST [--note TEXT]``; the exit status."""
    parser = argparse.ArgumentParser(prog=PROG)
    sub = parser.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("export", help="copy a report without videos and SVGs")
    ex.add_argument("src", type=Path)
    ex.add_argument("dst", type=Path)
    ex.add_argument("--note", default=None)
    args = parser.parse_args(argv)
    try:
        files = export_reference(args.src, args.dst, args.note)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"written: {len(files)} files under {args.dst}")
    return 0
