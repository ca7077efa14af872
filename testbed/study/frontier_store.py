"""The frontier's finished points on disk, pinned to their inputs, so a sweep resumes.

A 1000-run sweep takes hours on two cores; each point (one controller at one knob value over
the N seeds) is stored as soon as it is done, under ``OUT/points/``, with what made it:

- ``inputs``: the controller's pin (:func:`testbed.campaign.pins.controller_pin`: the factory
  and the sha256 of the stored files it loads, or a controller file's path and hashes), the
  knob and its value, the sha256 of the resolved scenario and of the seed list;
- ``code``: the package version and the sha256 of the testbed's Python sources
  (:func:`testbed.campaign.pins.code_pin`) when the point was computed.

A later sweep into the same folder reuses a point only when its ``inputs`` are the same, and
recomputes it otherwise (a changed controller file, scenario or seed list is never mixed in).
Points computed by other code versions are reused and *named*: the tables say how many code
versions made them, and ``frontier.json`` lists each point's. Several sweeps may share a folder
(e.g. the MPC rows in one process, the rest in another), and a last one with every controller
writes the tables from the stored points alone. Files are written atomically.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from testbed.campaign.pins import code_pin, controller_pin, sha256_json
from testbed.scenarios import Scenario
from testbed.study import fmt
from testbed.study.frontier import Point

#: Subfolder of the frontier's output folder holding one JSON file per point.
POINTS_DIR = "points"


class PointStore:
    """Finished points of sweeps on one scenario and seed list, under ``out/points``.

    Parameters
    ----------
    out : Path
        The frontier's output folder.
    scenario : Scenario
        The resolved scenario of the sweep.
    seeds : sequence of int
        The seeds every point runs.

    """

    def __init__(self, out: str | Path, scenario: Scenario, seeds: Sequence[int]) -> None:
        self.root = Path(out) / POINTS_DIR
        self._scenario_sha = sha256_json(scenario.to_dict())
        self._seeds_sha = sha256_json([int(s) for s in seeds])
        self._code = code_pin()
        self._pins: dict[str, dict[str, Any]] = {}
        #: Per "name@margin": {"code": ..., "reused": bool} of every point handed out.
        self.provenance: dict[str, dict[str, Any]] = {}

    def _path(self, name: str, knob: str, margin: float) -> Path:
        safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
        return self.root / safe / f"{knob}={margin * 1e3:.6g}mm.json"

    def _inputs(self, name: str, knob: str, margin: float) -> dict[str, Any]:
        if name not in self._pins:
            self._pins[name] = controller_pin(name)
        return {"controller": name, "controller_pin": self._pins[name], "knob": knob,
                "margin_m": float(margin), "scenario_sha256": self._scenario_sha,
                "seeds_sha256": self._seeds_sha}

    def load(self, name: str, knob: str, margin: float) -> Point | None:
        """The stored point made from the same inputs, or None (absent, damaged or stale)."""
        path = self._path(name, knob, margin)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if data["inputs"] != self._inputs(name, knob, margin):
                return None
            point = Point(**data["point"])
        except (OSError, ValueError, KeyError, TypeError):
            return None
        self.provenance[f"{name}@{margin}"] = {"code": data.get("code"), "reused": True}
        return point

    def save(self, name: str, knob: str, margin: float, point: Point) -> Path:
        """Store ``point`` with its inputs and this process's code pin (atomic replace)."""
        path = self._path(name, knob, margin)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {"inputs": self._inputs(name, knob, margin), "code": self._code,
                "point": dataclasses.asdict(point)}
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1, default=fmt.jsonable) + "\n", encoding="utf-8")
        os.replace(tmp, path)
        self.provenance[f"{name}@{margin}"] = {"code": self._code, "reused": False}
        return path

    def code_versions(self) -> list[str]:
        """The distinct source hashes of the points handed out so far."""
        return sorted({(p["code"] or {}).get("source_sha256", "unknown")
                       for p in self.provenance.values()})
