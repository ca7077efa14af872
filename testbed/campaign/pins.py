"""Pinned inputs: what a campaign's controllers and scenario were, by content, when it started.

A pin is plain JSON data stored in the manifest. For a controller file (``NAME.npz`` with its
``NAME.json`` sidecar) it holds the resolved absolute path and the sha256 of both files (a
missing file is pinned as missing: its runs are failure rows, and a file that appears later is
a change). For a registered name it holds the factory name, the package version and the sha256
of the stored files (``controllers/synthesized/``) the factory loads, found by building the
controller once while an audit hook notes the files it opens (``mu_cbf``: ``mu.npz`` and
``mu.json``; ``mpc``: ``outer_loop.model.npz``; a synthesized design: its ``.npz`` and
``.json``), so a new factory needs no list kept here. The scenario is pinned by the sha256 of
its resolved ``to_dict()``.

A resume recomputes every pin (a file controller from its stored absolute path, so it works
from any working directory) and refuses, naming the change, when one differs.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

from testbed.runner.provenance import PACKAGE, package_version, source_sha256
from testbed.scenarios import Scenario

__all__ = ["MISSING", "PACKAGE", "code_pin", "controller_pin", "describe_changes",
           "is_file_controller", "make_pins", "package_version", "repin", "sha256_file",
           "sha256_json", "source", "stored_files"]
MISSING = "missing"
#: Paths opened while :func:`stored_files` builds a controller (None: not tracing).
_opened: list[str] | None = None
_hooked = False


def _audit(event: str, args: tuple[Any, ...]) -> None:
    """Audit hook: note the paths opened while tracing (cheap no-op otherwise)."""
    if _opened is not None and event == "open" and args and isinstance(args[0], (str, Path)):
        _opened.append(str(args[0]))


def stored_files(name: str) -> list[str]:
    """Stored controller files that building registered controller ``name`` opens.

    Paths relative to ``controllers/synthesized/`` (a regime's designs: ``REGIME/NAME.npz``).

    A controller that fails to build opens what it opened before failing (its runs will be
    failure rows; a file that appears later then changes the pin).
    """
    global _opened, _hooked
    from controllers.registry import SYNTHESIZED_DIR, make_controller

    if not _hooked:
        sys.addaudithook(_audit)
        _hooked = True
    _opened = []
    try:
        make_controller(name)
    except Exception:  # noqa: BLE001 - a controller that cannot be built: failure rows
        pass
    finally:
        opened, _opened = _opened, None
    root = SYNTHESIZED_DIR.resolve()
    found = {Path(p).resolve() for p in opened}
    return sorted(p.relative_to(root).as_posix() for p in found
                  if p.is_relative_to(root))  # a regime's designs: REGIME/NAME.npz


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes, or ``"missing"`` when it is not a file."""
    if not path.is_file():
        return MISSING
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sha256_json(data: Any) -> str:
    """Hex sha256 of canonical JSON (sorted keys, no spaces) of ``data``."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def code_pin() -> dict[str, str]:
    """The code that runs: the package version and a sha256 of its Python sources.

    The hash covers every ``.py`` file of the ``testbed`` and ``controllers`` packages as
    loaded, each with its path relative to the package, in sorted order
    (:func:`testbed.runner.provenance.source_sha256`, whose first 12 digits every run's
    ``code_version`` carries).
    """
    return {"version": package_version(), "source_sha256": source_sha256()}


def is_file_controller(name: str) -> bool:
    """Whether ``name`` names a controller file rather than a registered controller."""
    from controllers.registry import BUILTIN

    return name not in BUILTIN and name.endswith((".npz", ".json"))


def controller_pin(name: str, stored: dict[str, Any] | None = None) -> dict[str, Any]:
    """The pin of controller ``name`` as it is now.

    Parameters
    ----------
    name : str
        Registered name or controller file path (relative paths resolve against the working
        directory).
    stored : dict, optional
        The pin stored at the start: a file controller is then hashed at its stored absolute
        path, wherever this runs from.

    """
    from controllers.lti.spec import controller_files
    from controllers.registry import SYNTHESIZED_DIR

    if is_file_controller(name):
        where = Path(stored["path"]) if stored else Path(name).expanduser().resolve()
        npz, side = controller_files(where)
        return {"kind": "file", "path": str(npz),
                "files": {npz.name: sha256_file(npz), side.name: sha256_file(side)}}
    return {"kind": "registered", "factory": name, "version": package_version(),
            "files": {f: sha256_file(SYNTHESIZED_DIR / f) for f in stored_files(name)}}


def source(name: str, pin: dict[str, Any] | None) -> str:
    """What to build: the pinned absolute path of a file controller, else the name."""
    if pin is not None and pin.get("kind") == "file":
        return str(pin["path"])
    return name


def make_pins(scenario: Scenario, controllers: tuple[str, ...]) -> dict[str, Any]:
    """The pins of a new campaign: every controller (resolved now), the scenario, the code."""
    return {"scenario_sha256": sha256_json(scenario.to_dict()),
            "controllers": {n: controller_pin(n) for n in controllers}, "code": code_pin()}


def repin(stored: dict[str, Any], scenario: Scenario) -> dict[str, Any]:
    """The pins of a stored campaign recomputed now (file controllers at their stored paths)."""
    return {"scenario_sha256": sha256_json(scenario.to_dict()),
            "controllers": {n: controller_pin(n, p) for n, p in stored["controllers"].items()}}


def describe_changes(stored: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """One phrase per pinned input that differs between ``stored`` and ``now``."""
    changes = []
    if stored["scenario_sha256"] != now["scenario_sha256"]:
        changes.append("the scenario (its resolved content hash differs from the stored one)")
    for name, old in stored["controllers"].items():
        new = now["controllers"].get(name)
        if new is None or new == old:
            continue
        if old.get("version") != new.get("version"):
            changes.append(f"controller {name!r}: package version {old.get('version')} -> "
                           f"{new.get('version')}")
        where = Path(old["path"]).parent if old.get("kind") == "file" else Path("synthesized")
        for file in sorted(set(old["files"]) | set(new["files"])):
            digest, now_digest = old["files"].get(file, MISSING), new["files"].get(file, MISSING)
            if now_digest == digest:
                continue
            what = ("is missing" if now_digest == MISSING else "appeared" if digest == MISSING
                    else "content changed")
            changes.append(f"controller {name!r}: file {where / file} {what}")
    return changes
