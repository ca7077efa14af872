"""The matched study's files: ``matched.json``, ``matched.md`` and the figure, as one set.

They are replaced together (:func:`testbed.campaign.signals.write_together`), so an
interrupted write leaves the previous set; every file names the run it belongs to
(``run_id``: the study's code pin and settings, hashed). Non-finite numbers are written as
JSON null and named under ``"nonfinite"`` (an estimate with no interval has ``upper`` null
and says why in its ``note``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from testbed.campaign.manifest import json_text
from testbed.campaign.signals import check_together, named_run, run_id_line, write_together
from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study import fmt
from testbed.study.frontier.matched.figure import figure
from testbed.study.frontier.matched.tables import markdown

#: The files of one study, in ``out``.
FILES = ("matched.json", "matched.md", "matched.png", "matched.svg")


def run_id(data: dict[str, Any]) -> str:
    """12 hex digits naming one study: its code, scenario, settings and designs."""
    key = json.dumps([data["code"], data["scenario"], data["settings"],
                      [r["controller"] for r in data["rows"]]], sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:12]


def write(data: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write the study's files into ``out`` (created) as one set; their paths by name."""
    data = {**data, "run_id": run_id(data)}
    text = json_text(data, default=fmt.jsonable)  # NaN, inf: null, named under "nonfinite"
    md = f"{markdown(data)}\n\n{run_id_line(data['run_id'])}\n"
    paths = write_together(out, {
        "matched.json": lambda p: p.write_text(text, encoding="utf-8"),
        "matched.md": lambda p: p.write_text(md, encoding="utf-8"),
        "matched.png": lambda p: figure(data, p),
        "matched.svg": lambda p: None,  # written beside the PNG by ``figure``
    }, data["run_id"])
    return {name: paths[name] for name in FILES}


def read(out: str | Path, scenario: Scenario | None = None) -> dict[str, Any]:
    """The data of a stored study (``OUT/matched.json``), checked against ``scenario``.

    Raises
    ------
    TestbedError
        The file is missing or not a matched study, it was run on another scenario, or its
        files are a mix of two runs.

    """
    path = Path(out) / "matched.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TestbedError(f"{path}: not a readable matched study ({exc}); run `python -m "
                           "testbed matched --out DIR` first") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise TestbedError(f"{path}: not a matched.json (no rows)")
    check_together(path.parent, {"matched.json": data.get("run_id"),
                                 "matched.md": named_run(path.with_name("matched.md"))})
    if scenario is not None and data.get("scenario") != json.loads(
            json.dumps(scenario.to_dict(), default=fmt.jsonable)):
        raise TestbedError(f"{path}: run on scenario {data.get('scenario', {}).get('name')!r}, "
                           f"not on this comparison's {scenario.name!r} (settings differ)")
    return data
