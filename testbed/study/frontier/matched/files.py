"""The matched study's files: ``matched.json``, ``matched.md`` and the figure, as one set.

They are written into a fresh folder beside ``out`` and moved in file by file with
``os.replace`` only once all of them exist, so an interrupted write leaves the previous set;
every file names the run it belongs to (``run_id``: the study's code pin and settings,
hashed). Non-finite numbers are written as JSON null (an estimate with no interval has
``upper`` null and says why in its ``note``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study import fmt
from testbed.study.frontier.matched.figure import figure
from testbed.study.frontier.matched.tables import markdown

#: The files of one study, in ``out``.
FILES = ("matched.json", "matched.md", "matched.png", "matched.svg")


def finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON null)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def run_id(data: dict[str, Any]) -> str:
    """12 hex digits naming one study: its code, scenario, settings and designs."""
    key = json.dumps([data["code"], data["scenario"], data["settings"],
                      [r["controller"] for r in data["rows"]]], sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:12]


def write(data: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write the study's files into ``out`` (created) as one set; their paths by name."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = {**data, "run_id": run_id(data)}
    stage = Path(tempfile.mkdtemp(prefix=".matched-", dir=out))
    try:
        text = json.dumps(finite(data), indent=2, allow_nan=False, default=fmt.jsonable)
        (stage / "matched.json").write_text(text + "\n")
        (stage / "matched.md").write_text(markdown(data) + f"\n\nRun id: `{data['run_id']}`.\n")
        figure(data, stage / "matched.png")
        for name in FILES:
            os.replace(stage / name, out / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return {name: out / name for name in FILES}


def read(out: str | Path, scenario: Scenario | None = None) -> dict[str, Any]:
    """The data of a stored study (``OUT/matched.json``), checked against ``scenario``.

    Raises
    ------
    TestbedError
        The file is missing or not a matched study, or it was run on another scenario.

    """
    path = Path(out) / "matched.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TestbedError(f"{path}: not a readable matched study ({exc}); run `python -m "
                           "testbed matched --out DIR` first") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise TestbedError(f"{path}: not a matched.json (no rows)")
    if scenario is not None and data.get("scenario") != json.loads(
            json.dumps(scenario.to_dict(), default=fmt.jsonable)):
        raise TestbedError(f"{path}: run on scenario {data.get('scenario', {}).get('name')!r}, "
                           f"not on this comparison's {scenario.name!r} (settings differ)")
    return data
