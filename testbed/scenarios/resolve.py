"""The one resolver: a registered name, a JSON or TOML file and ``--set`` overrides -> Scenario.

- a registered name (``paper``) is :data:`testbed.scenarios.registry.SCENARIOS`' entry;
- a ``.json`` file is a whole scenario (every field of :meth:`Scenario.to_dict`; a file that
  lacks one is refused rather than filled with defaults), or names a ``base`` and holds
  overrides on it, like a TOML file;
- a ``.toml`` file is overrides on a base scenario (``base = "paper"``, default ``nominal``),
  with the keys of :mod:`testbed.scenarios.overrides`;
- ``--set KEY=VALUE`` overrides come last; one that the result ignores is refused
  (:func:`testbed.scenarios.overrides.check_used`).

A number that is not finite (``NaN``, ``Infinity``, ``1e999`` in a JSON file) is refused.

A file that is missing, not UTF-8 or not valid JSON/TOML is refused with one line that names it.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from testbed.errors import ScenarioError
from testbed.scenarios.overrides import apply_overrides, check_used, parse_assignments
from testbed.scenarios.registry import SCENARIOS
from testbed.scenarios.spec import Scenario

#: Base scenario of a TOML file that names none.
DEFAULT_BASE = "nominal"
#: File suffixes the resolver reads.
FILE_SUFFIXES = (".json", ".toml")


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario file {str(path)!r} is not UTF-8 text: {exc}") from None


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{dotted}."))
        else:
            out[dotted] = value
    return out


def _missing_fields(data: Mapping[str, Any], template: Mapping[str, Any],
                    prefix: str = "") -> list[str]:
    """Dotted names of the fields of ``template`` that ``data`` lacks (sections recursed)."""
    out = []
    for key, value in template.items():
        if key not in data:
            out.append(prefix + key)
        elif isinstance(value, dict) and isinstance(data[key], Mapping):
            out += _missing_fields(data[key], value, f"{prefix}{key}.")
    return out


def _refuse_constant(text: str) -> Any:
    raise ScenarioError(f"a scenario holds finite numbers only, got {text}")


def _finite(value: float, text: str) -> float:
    if not math.isfinite(value):
        raise ScenarioError(f"a scenario holds finite numbers only, got {text} (= {value})")
    return value


def _load_json(path: Path) -> Scenario:
    """A whole scenario (every field, as ``show --json`` writes), or overrides on a ``base``."""
    try:
        data = json.loads(_read_text(path), parse_constant=_refuse_constant,
                          parse_float=lambda text: _finite(float(text), text))
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a scenario must be a JSON object, got "
                            f"{type(data).__name__}")
    if "base" in data:
        base = data.pop("base")
        if not isinstance(base, str):
            raise ScenarioError(f"{path}: base must be a scenario name, got {base!r}")
        try:
            return apply_overrides(resolve_scenario(base), _flatten(data))
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: {exc}") from None
    missing = _missing_fields(data, Scenario(str(data.get("name") or "x")).to_dict())
    if missing:
        raise ScenarioError(
            f"{path} is not a whole scenario: it lacks {', '.join(missing)}; write every field "
            "(python -m testbed show --scenario NAME --json) or name a \"base\" scenario")
    return Scenario.from_dict(data)


def _load_toml(path: Path, base: str | None) -> Scenario:
    try:
        table = tomllib.loads(_read_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None
    in_file = table.pop("base", None)
    if in_file is not None and not isinstance(in_file, str):
        raise ScenarioError(f"{path}: base must be a scenario name, got {in_file!r}")
    if base is not None and in_file is not None and base != in_file:
        raise ScenarioError(f"{path} says base = {in_file!r} but --scenario is {base!r}; "
                            "give one of them")
    try:
        return apply_overrides(resolve_scenario(in_file or base or DEFAULT_BASE), _flatten(table))
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def load_scenario_file(path: str | Path, base: str | None = None) -> Scenario:
    """The scenario a ``.json`` (whole scenario) or ``.toml`` (overrides on a base) file holds.

    Parameters
    ----------
    path : str or Path
        The file; its suffix picks the format.
    base : str, optional
        The base of a TOML file given by the caller (``--scenario``); a different ``base`` in
        the file is an error, not a silent choice. A JSON file takes none.

    """
    path = Path(path)
    if path.suffix == ".json":
        if base is not None:
            raise ScenarioError("a .json --scenario-file is a whole scenario; drop --scenario")
        return _load_json(path)
    if path.suffix == ".toml":
        return _load_toml(path, base)
    raise ScenarioError(f"scenario file {str(path)!r} must end in .json or .toml")


def resolve_scenario(scenario: str | None = None, file: str | Path | None = None,
                     sets: Iterable[str] = ()) -> Scenario:
    """The scenario of a command line: ``--scenario``, ``--scenario-file``, then ``--set``.

    Parameters
    ----------
    scenario : str, optional
        A registered name, or the path of a ``.json``/``.toml`` file.
    file : str or Path, optional
        A ``.toml`` file of overrides on ``scenario`` (or on its own ``base``), or a whole
        ``.json`` scenario (then ``scenario`` must be None).
    sets : iterable of str
        ``KEY=VALUE`` overrides, applied last.

    """
    if file is not None:
        base = load_scenario_file(file, scenario)
    elif scenario is not None and scenario.endswith(FILE_SUFFIXES):
        base = load_scenario_file(scenario)
    elif scenario is not None:
        base = SCENARIOS.get(scenario)
    else:
        raise ScenarioError("give --scenario NAME or --scenario-file FILE")
    overrides = parse_assignments(sets)
    out = apply_overrides(base, overrides)
    check_used(out, overrides, base.name)  # every --set acts or is refused
    return out
