"""A stored design's sidecar ``NAME.json``: its fields checked, its stamp tying it to its data.

Every field of a sidecar is checked for its type and range before a design is built from it
(:func:`read_sidecar`); the parameters of its measurement groups by the same rule as the
command line's safety knob (:func:`check_margin`, which :mod:`controllers.knobs` applies to
``--margin``, ``NAME@M`` and ``frontier --grid``; it lives here, below the knobs, because a
sidecar's ``activation_m`` *is* the knob ``h_act``).

The stamp (``"integrity"``) records the sha256 of ``NAME.npz``, of ``NAME.plant.npz`` (null when
the design has none) and of the sidecar's own content (canonical JSON of every other field), so
a loader refuses an ``.npz`` that is not the sidecar's (two designs swapped, one edited), a
sidecar changed after it was stamped (an edit, a flipped bit) and, where the plant is read
(:func:`testbed.design.stored.load_analysis`), a plant that is not the stamped one: a design
either loads exactly as stamped or not at all. :func:`controllers.lti.spec.stamp_sidecar`
writes the stamp (``python -m testbed stamp``); every save of a design writes it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from testbed.errors import ControllerError

SCHEMA_VERSION = 1
#: The key of the stamp in a sidecar.
INTEGRITY = "integrity"
#: Keys a sidecar may hold (``docs`` of :mod:`controllers.lti.spec`).
KEYS = frozenset({"schema_version", "name", "command_level", "dt", "inputs", "input_names",
                  "input_units", "output_names", "output_units", "feedforward", "input_params",
                  "plant_hash", "regime", "synthesis", INTEGRITY})
REQUIRED = ("name", "command_level", "dt", "inputs")
#: Largest value of any safety knob [m]: a clearance near the obstacle; half a metre already
#: reaches past the reference circle (radius 0.15 m) and the safety ring (0.2 m).
MAX_MARGIN_M = 0.5
#: The knob each group parameter is (checked by :func:`check_margin` with that knob's rule).
PARAM_KNOBS: dict[tuple[str, str], str] = {("safety_signal", "activation_m"): "h_act"}
_HEX = re.compile(r"[0-9a-f]{64}")
_REGIME = re.compile(r"[A-Za-z0-9_.-]+")
_STAMP = "python -m testbed stamp"


def check_margin(value: Any, knob: str | None = None, who: str = "safety knob") -> float:
    """The one rule of a safety knob value [m]: a finite number in [0, MAX_MARGIN_M] (h_act > 0).

    Parameters
    ----------
    value : Any
        The value (a bool, a string, None, NaN or inf is refused).
    knob : str, optional
        ``"h_act"`` (an activation level: > 0), ``"d_m"`` or ``"m"`` (>= 0); None: unknown yet
        (>= 0; the controller's own rule applies when it is built).
    who : str
        What the message names (``"dsa_mu"``, ``"--margin"``, a sidecar's path).

    Raises
    ------
    ControllerError
        Naming ``who``, the knob, the range and the value.

    """
    low = "> 0" if knob == "h_act" else ">= 0"
    ok = (isinstance(value, int | float) and not isinstance(value, bool)
          and math.isfinite(value) and 0 <= value <= MAX_MARGIN_M
          and (value > 0 or knob != "h_act"))
    if not ok:
        raise ControllerError(f"{who}: {knob or 'the safety knob'} must be a finite number "
                              f"{low} and <= {MAX_MARGIN_M:g} [m], got {value!r}")
    return float(value)


def parse_margin(text: str, who: str = "safety knob") -> float:
    """A knob value from text (``--margin``, ``NAME@M``, a grid), by :func:`check_margin`."""
    try:
        value: Any = float(text)
    except (TypeError, ValueError):
        value = text
    return check_margin(value, None, who)


def check_input_params(params: Any, groups: Mapping[str, tuple[str, ...]],
                       who: str) -> dict[str, dict[str, float]]:
    """``input_params`` checked: known groups, known parameters, values in range.

    ``groups`` maps each measurement group to the parameter names it takes. A knob parameter
    (:data:`PARAM_KNOBS`) follows :func:`check_margin`; any other must be a finite number.
    """
    if not isinstance(params, Mapping):
        raise ControllerError(f"{who}: input_params must be an object of groups, got {params!r}")
    out: dict[str, dict[str, float]] = {}
    for group, values in params.items():
        if group not in groups:
            raise ControllerError(f"{who}: input_params has unknown group {group!r}; valid: "
                                  f"{sorted(groups)}")
        if not isinstance(values, Mapping):
            raise ControllerError(f"{who}: input_params.{group} must be an object of numbers, "
                                  f"got {values!r}")
        unknown = sorted(set(values) - set(groups.get(group, ())))
        if unknown:
            raise ControllerError(f"{who}: input_params.{group} has unknown parameters "
                                  f"{unknown}; it takes {list(groups.get(group, ())) or 'none'}")
        checked = {}
        for key, value in values.items():
            knob = PARAM_KNOBS.get((group, key))
            if knob is not None:
                checked[key] = check_margin(value, knob, f"{who}: input_params.{group}.{key}")
            elif (isinstance(value, bool) or not isinstance(value, int | float)
                  or not math.isfinite(value)):
                raise ControllerError(f"{who}: input_params.{group}.{key} must be a finite "
                                      f"number, got {value!r}")
            else:
                checked[key] = float(value)
        out[group] = checked
    return out


def _fail(side: Path, key: str, expected: str, value: Any) -> None:
    raise ControllerError(f"{side}: {key} must be {expected}, got {value!r}")


def _strings(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def read_sidecar(side: Path) -> dict[str, Any]:
    """The sidecar's JSON object, every field of the right type and in range.

    Raises
    ------
    ControllerError
        Naming the file, the field, what it must be and what it is.

    """
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ControllerError(f"{side}: sidecar is not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ControllerError(f"{side}: sidecar is not valid JSON: {exc}") from None
    except RecursionError:
        raise ControllerError(f"{side}: sidecar is not valid JSON (nested too deep)") from None
    if not isinstance(meta, dict) or meta.get("schema_version") != SCHEMA_VERSION:
        found = meta.get("schema_version") if isinstance(meta, dict) else type(meta).__name__
        raise ControllerError(f"{side}: expected schema_version {SCHEMA_VERSION}, got {found!r}")
    unknown = sorted(set(meta) - KEYS)
    if unknown:
        raise ControllerError(f"{side}: unknown sidecar keys {unknown}; valid: {sorted(KEYS)}")
    for key in REQUIRED:
        if key not in meta:
            raise ControllerError(f"{side}: sidecar lacks required key {key!r}")
    dt = meta["dt"]
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
        _fail(side, "dt", "a positive number of seconds", dt)
    if not isinstance(meta["name"], str) or not meta["name"].strip():
        _fail(side, "name", "a non-empty string", meta["name"])
    if meta["command_level"] not in ("velocity", "torque"):
        _fail(side, "command_level", "'velocity' or 'torque'", meta["command_level"])
    if not _strings(meta["inputs"]):
        _fail(side, "inputs", "a list of group names", meta["inputs"])
    for key in ("input_names", "input_units", "output_names", "output_units"):
        if key in meta and not _strings(meta[key]):
            _fail(side, key, "a list of strings", meta[key])
    ff = meta.get("feedforward")
    if ff is not None and (not isinstance(ff, str) or not ff):
        _fail(side, "feedforward", "a measurement group name or null (no feedforward)", ff)
    if not isinstance(meta.get("input_params", {}), dict):
        _fail(side, "input_params", "an object of groups", meta["input_params"])
    plant_hash = meta.get("plant_hash")
    if plant_hash is not None and not (isinstance(plant_hash, str)
                                       and plant_hash.startswith("sha256:")
                                       and _HEX.fullmatch(plant_hash[7:])):
        _fail(side, "plant_hash", "'sha256:<64 hex digits>' or null", plant_hash)
    regime = meta.get("regime")
    if "regime" in meta and not (isinstance(regime, str) and _REGIME.fullmatch(regime)):
        _fail(side, "regime", "a regime name (letters, digits, _ . -)", regime)
    if not isinstance(meta.get("synthesis", {}), dict):
        _fail(side, "synthesis", "an object", meta["synthesis"])
    return meta


def check_derived(side: Path, meta: Mapping[str, Any], expected: Mapping[str, Any]) -> None:
    """Refuse signal names or units that differ from those the design's groups imply."""
    for key in ("input_names", "input_units", "output_names", "output_units"):
        if key in meta and list(meta[key]) != list(expected[key]):
            raise ControllerError(f"{side}: {key} {meta[key]} do not match the design's groups "
                                  f"and command level, which give {expected[key]}")


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def content_sha256(meta: Mapping[str, Any]) -> str:
    """sha256 of a sidecar's content: canonical JSON of it, its stamp's own hash left out."""
    stamp = meta.get(INTEGRITY)
    body = dict(meta)
    if isinstance(stamp, Mapping):
        body[INTEGRITY] = {k: v for k, v in stamp.items() if k != "sidecar_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def plant_file(npz: Path) -> Path:
    """``NAME.plant.npz`` beside ``NAME.npz`` (what the design was certified on)."""
    return npz.with_name(npz.name[: -len(".npz")] + ".plant.npz")


def stamped(meta: Mapping[str, Any], npz: Path, plant: Path | None) -> dict[str, Any]:
    """``meta`` with the stamp of ``npz`` (and ``plant``, None: the design has none)."""
    body = {k: v for k, v in meta.items() if k != INTEGRITY}
    body[INTEGRITY] = {"npz_sha256": sha256_file(npz),
                       "plant_npz_sha256": None if plant is None else sha256_file(plant)}
    body[INTEGRITY]["sidecar_sha256"] = content_sha256(body)
    return body


def write_sidecar(side: Path, meta: Mapping[str, Any]) -> None:
    """Write ``meta`` as the sidecar (indented JSON), atomically: all of it or none."""
    text = json.dumps(meta, indent=2, allow_nan=True) + "\n"
    tmp = side.with_name(f".{side.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, side)
    finally:
        tmp.unlink(missing_ok=True)


def _fix(side: Path) -> str:
    return (f"re-synthesize (python -m testbed synthesize), or, if these files do belong "
            f"together, stamp them: {_STAMP} {side}")


def verify_stamp(side: Path, npz: Path, meta: Mapping[str, Any], *, plant: bool) -> None:
    """Refuse a sidecar without a stamp, changed since it, or whose files are not the stamped ones.

    ``plant``: check ``NAME.plant.npz`` too (its consumers do; the controller never reads it).

    Raises
    ------
    ControllerError
        One line naming both files and the fix (re-synthesize, or ``python -m testbed stamp``).

    """
    stamp = meta.get(INTEGRITY)
    if stamp is None:
        raise ControllerError(
            f"{side}: the sidecar records no sha256 of {npz.name} (it was written before designs "
            f"were stamped, or by hand), so nothing ties it to its data; check that {npz.name} is "
            f"its design, then stamp it: {_STAMP} {side} (or re-synthesize)")
    keys = {"npz_sha256", "plant_npz_sha256", "sidecar_sha256"}
    plant_sum = stamp.get("plant_npz_sha256") if isinstance(stamp, dict) else None
    if (not isinstance(stamp, dict) or set(stamp) != keys
            or not all(isinstance(stamp[k], str) and _HEX.fullmatch(stamp[k])
                       for k in ("npz_sha256", "sidecar_sha256"))
            or not (plant_sum is None
                    or (isinstance(plant_sum, str) and _HEX.fullmatch(plant_sum)))):
        raise ControllerError(f"{side}: its stamp ({INTEGRITY!r}) is malformed; {_fix(side)}")
    if content_sha256(meta) != stamp["sidecar_sha256"]:
        raise ControllerError(
            f"{side}: the sidecar changed after it was stamped (its content no longer has the "
            f"sha256 it records: an edit or damage), so it may no longer describe {npz.name}; "
            f"restore it or re-synthesize, or, if the edit is intended, stamp it again: "
            f"{_STAMP} {side}")
    found = sha256_file(npz)
    if found != stamp["npz_sha256"]:
        raise ControllerError(
            f"{npz} is not the design its sidecar {side} was stamped with (sha256 {found[:12]}..., "
            f"the sidecar records {stamp['npz_sha256'][:12]}...: files swapped, edited or "
            f"re-synthesized apart); {_fix(side)}")
    if plant:
        _verify_plant(side, plant_file(npz), plant_sum)


def _verify_plant(side: Path, plant: Path, plant_sum: str | None) -> None:
    if plant_sum is None:
        raise ControllerError(f"{side} records no plant, so {plant.name} is not tied to it; "
                              f"{_fix(side)}")
    if not plant.is_file():
        raise ControllerError(f"{plant} is missing: the sidecar {side} records the plant "
                              f"{plant.name[: -len('.plant.npz')]} was certified on; restore it "
                              "or re-synthesize")
    found = sha256_file(plant)
    if found != plant_sum:
        raise ControllerError(
            f"{plant} is not the plant its sidecar {side} was stamped with (sha256 "
            f"{found[:12]}..., the sidecar records {plant_sum[:12]}...); {_fix(side)}")
