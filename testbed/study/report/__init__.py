"""The report of ``reproduce``: ``index.html`` and ``README.md`` from one plain-data context.

:func:`write_report` turns a :class:`testbed.study.reproduce.reproduction.Reproduction` into a
*context* (tables as rows of strings, figure and video paths relative to the report, the scenario,
the formulation, versions, machine, stage times), stores it as ``report.json`` together with
``numbers.json`` (the deterministic numbers: no wall or CPU times) and renders both documents
with :func:`render_report`. The renderer links a figure, video or file only if it exists under
the report directory, so :func:`export_reference` can copy a report without its videos (and
without SVGs) and render it again, e.g. into ``docs/reference-report/``::

    python -m testbed.study.report export report/ docs/reference-report/

Modules: :mod:`.context` (context, numbers, :func:`write_report`), :mod:`.tables` (the
tables), :mod:`.render` (HTML and Markdown), :mod:`.export` (the reference copy and its
command line), :mod:`.layout` (file names, figure titles).
"""

from __future__ import annotations

from testbed.study.report.context import (
    build_context,
    dependency_versions,
    figure_summary,
    machine,
    numbers,
    write_report,
)
from testbed.study.report.export import export_reference, main
from testbed.study.report.layout import CONTEXT, EXPORTED, FIGURE_TITLES, MANIFEST, NUMBERS
from testbed.study.report.render import render_report
from testbed.study.report.tables import all_tables

__all__ = ["CONTEXT", "EXPORTED", "FIGURE_TITLES", "MANIFEST", "NUMBERS", "all_tables",
           "build_context", "dependency_versions", "export_reference", "figure_summary",
           "machine", "main", "numbers", "render_report", "write_report"]
