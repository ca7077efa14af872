"""Custom scenarios without code: ``--set KEY=VALUE`` overrides and ``--scenario-file my.toml``.

A custom scenario is a base scenario (registered name or ``.json`` file) plus overrides. Keys are
either one of the short keys below, or the dotted path of any field of
:meth:`testbed.scenarios.spec.Scenario.to_dict` (``obstacle.intrusion_m``, ``disturbance.enabled``,
``path.radius``, ``settle_band_m``, ...). Every result is rebuilt through
:meth:`Scenario.from_dict`, so the scenario's own validation applies.

Short keys (units in brackets):

=========================  ====================================================================
``mass_scale``             3 link mass factors; sets ``uncertainty.mode = "fixed"``
``inertia_scale``          3 link inertia factors; sets ``uncertainty.mode = "fixed"``
``obstacle.position``      true obstacle centre [x, y] [m] (replaces angle + intrusion placement)
``obstacle.position_error`` std of the believed centre's error per axis [m]
``disturbance.scale``      factor on the tau_d amplitudes (>= 0); the disturbance must be enabled
``torque_limit``           3 actuator torque limits [N m]
``noise.q``                joint-angle sensor noise std [rad]
``noise.qdot``             joint-velocity sensor noise std [rad/s]
``duration``               simulated time [s]; the settle window is clipped into it
=========================  ====================================================================

With ``mass_scale`` alone the inertias keep the base's fixed factors (1 unless the base is a
``fixed`` scenario); give both for a corner. A scenario changed by overrides is renamed
``BASE+custom`` unless ``name`` is set, so its results are never filed under the base's name.

A ``--set`` key that the scenario would ignore is refused, naming the setting that would use it
(:data:`USED_WHEN`): the mass and inertia factors act only in ``uncertainty.mode = "fixed"``
(the short keys set that mode), ``uncertainty.spread`` only in ``"sampled"``, the
disturbance's fields only when it is enabled, and ``obstacle.angle`` / ``intrusion_m`` only
while no ``obstacle.position`` is set. (A TOML file may hold such keys: the falsifier's
``worst.toml`` writes every field of a scenario.)

A TOML scenario file holds the same keys, flat or as tables, plus ``base`` (the scenario they
modify, default ``nominal``)::

    base = "paper"
    name = "heavy_payload"
    mass_scale = [1.2, 1.2, 1.2]
    inertia_scale = [1.2, 1.2, 1.2]
    torque_limit = [30, 20, 10]

    [obstacle]
    position = [1.05, 0.2]
    position_error = 0.01
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from testbed.errors import ScenarioError
from testbed.scenarios.spec import Scenario

#: Suffix of the name of a scenario changed by overrides (unless ``name`` is set).
CUSTOM_SUFFIX = "+custom"

Setter = Callable[[dict[str, Any], Any, str], None]


def _numbers(value: Any, n: int, key: str, *, positive: bool = False,
             nonneg: bool = False) -> list[float]:
    seq = value if isinstance(value, (list, tuple)) else [value] if n == 1 else None
    if seq is None or len(seq) != n or not all(_is_number(v) for v in seq):
        what = "a number" if n == 1 else f"{n} numbers, e.g. [{', '.join(['1.0'] * n)}]"
        raise ScenarioError(f"{key} must be {what}, got {value!r}")
    out = [float(v) for v in seq]
    if not all(math.isfinite(v) for v in out):
        raise ScenarioError(f"{key} must be finite, got {value!r}")
    if positive and min(out) <= 0:
        raise ScenarioError(f"{key} must be > 0, got {value!r}")
    if nonneg and min(out) < 0:
        raise ScenarioError(f"{key} must be >= 0, got {value!r}")
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _scale(field: str) -> Setter:
    def apply(d: dict[str, Any], value: Any, key: str) -> None:
        d["uncertainty"][field] = _numbers(value, 3, key, positive=True)
        d["uncertainty"]["mode"] = "fixed"

    return apply


def _scalar(section: str, field: str, *, positive: bool = False) -> Setter:
    def apply(d: dict[str, Any], value: Any, key: str) -> None:
        d[section][field] = _numbers(value, 1, key, positive=positive, nonneg=True)[0]

    return apply


def _position(d: dict[str, Any], value: Any, key: str) -> None:
    d["obstacle"]["position"] = _numbers(value, 2, key)


def _disturbance_scale(d: dict[str, Any], value: Any, key: str) -> None:
    factor = _numbers(value, 1, key, nonneg=True)[0]
    d["disturbance"]["amplitude"] = [a * factor for a in d["disturbance"]["amplitude"]]
    d.setdefault("_checks", []).append("disturbance.scale")


def _torque_limit(d: dict[str, Any], value: Any, key: str) -> None:
    d["actuation"]["torque_limits"] = _numbers(value, 3, key, positive=True)


def _duration(d: dict[str, Any], value: Any, key: str) -> None:
    duration = _numbers(value, 1, key, positive=True)[0]
    d["duration_s"] = duration
    d.setdefault("_checks", []).append("duration")


#: The short keys (see the module docstring), in the order they are applied.
SHORT_KEYS: dict[str, Setter] = {
    "mass_scale": _scale("mass_scale"),
    "inertia_scale": _scale("inertia_scale"),
    "obstacle.position": _position,
    "obstacle.position_error": _scalar("obstacle", "belief_error_std_m"),
    "disturbance.scale": _disturbance_scale,
    "torque_limit": _torque_limit,
    "noise.q": _scalar("noise", "q_std"),
    "noise.qdot": _scalar("noise", "qdot_std"),
    "duration": _duration,
}


#: Keys that act only under a setting: key -> (section, field, the values that use it, what to
#: write to use it). ``--set`` checks them on the scenario after every override.
USED_WHEN: dict[str, tuple[str, str, tuple[Any, ...], str]] = {
    **{f"{pre}{f}": ("uncertainty", "mode", ("fixed",), "--set mass_scale=[...] or "
                     "inertia_scale=[...] (they set mode fixed), or uncertainty.mode=fixed")
       for f in ("mass_scale", "inertia_scale") for pre in ("", "uncertainty.")},
    "uncertainty.spread": ("uncertainty", "mode", ("sampled",), "--set uncertainty.mode=sampled"),
    **{f"disturbance.{f}": ("disturbance", "enabled", (True,), "--set disturbance.enabled=true")
       for f in ("amplitude", "frequency", "phase", "start_s", "end_s")},
    **{f"obstacle.{f}": ("obstacle", "position", (None,), "a scenario without obstacle.position "
                         "(it places the obstacle itself)")
       for f in ("angle", "intrusion_m")},
}


def check_used(scenario: Scenario, overrides: Mapping[str, Any], base: str) -> None:
    """Refuse an override that ``scenario`` (``base`` with them applied) ignores.

    Raises
    ------
    ScenarioError
        Naming the key, the setting that makes it idle, the one that would use it, the fix.

    """
    data = scenario.to_dict()
    for key in overrides:
        if key not in USED_WHEN:
            continue
        section, field, values, fix = USED_WHEN[key]
        now = data[section][field]
        if now not in values:
            used = " or ".join(f"{section}.{field} = {_show(v)}" for v in values)
            raise ScenarioError(
                f"--set {key} has no effect on {base!r}: its {section}.{field} is {_show(now)}, "
                f"and only {used} uses it; use {fix}, or drop {key}")


def _show(value: Any) -> str:
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return str(value).lower()
    return repr(list(value)) if isinstance(value, (list, tuple)) else repr(value)


def field_keys(scenario: Scenario | None = None) -> list[str]:
    """Dotted paths of every scenario field (the long keys)."""
    data = (scenario or Scenario("x")).to_dict()
    keys = []
    for name, value in data.items():
        if isinstance(value, dict):
            keys += [f"{name}.{sub}" for sub in value]
        else:
            keys.append(name)
    return keys


def valid_keys() -> list[str]:
    """Every key ``--set`` accepts: the short keys, then the scenario's own fields."""
    return list(SHORT_KEYS) + [k for k in field_keys() if k not in SHORT_KEYS]


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``1.5``, ``[1, 2, 3]``, ``true``, ``"s"``), else text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def parse_assignment(text: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE`` into (key, parsed value); the key is checked against valid_keys."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ScenarioError(f"--set needs KEY=VALUE, got {text!r}; valid keys: "
                            f"{', '.join(valid_keys())}")
    _check_key(key)
    return key, parse_value(raw)


def parse_assignments(items: Iterable[str]) -> dict[str, Any]:
    """Every ``--set`` of a command line, in order (a later one replaces an earlier one)."""
    out: dict[str, Any] = {}
    for item in items:
        key, value = parse_assignment(item)
        out[key] = value
    return out


def _check_key(key: str) -> None:
    if key not in SHORT_KEYS and key not in field_keys():
        raise ScenarioError(f"unknown scenario key {key!r}; valid keys: {', '.join(valid_keys())}")


def apply_overrides(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """``scenario`` with ``overrides`` ({key: value}) applied and validated.

    Short keys are applied first (in :data:`SHORT_KEYS` order, so the result does not depend on
    the order on the command line), then the field keys. Raises ScenarioError with the key on
    any unknown key or bad value.
    """
    if not overrides:
        return scenario
    for key in overrides:
        _check_key(key)
    data = copy.deepcopy(scenario.to_dict())
    for key, setter in SHORT_KEYS.items():
        if key in overrides:
            setter(data, overrides[key], key)
    for key, value in overrides.items():
        if key in SHORT_KEYS:
            continue
        section, _, field = key.rpartition(".")
        target = data[section] if section else data
        target[field] = _like(target[field], value, key)
    checks = data.pop("_checks", [])
    if "duration" in checks or "duration_s" in overrides:
        _clip_settle_window(data, explicit="settle_window_s" in overrides)
    if "disturbance.scale" in checks and not data["disturbance"]["enabled"]:
        raise ScenarioError(
            f"disturbance.scale has no effect: the disturbance of {scenario.name!r} is off; "
            "add --set disturbance.enabled=true")
    if "name" not in overrides:
        data["name"] = scenario.name if scenario.name.endswith(CUSTOM_SUFFIX) else (
            scenario.name + CUSTOM_SUFFIX)
    try:
        return Scenario.from_dict(data)
    except ScenarioError as exc:
        raise ScenarioError(f"bad override ({', '.join(overrides)}): {exc}") from None


def _clip_settle_window(data: dict[str, Any], *, explicit: bool) -> None:
    """Clip the settle window into a changed duration (as ``montecarlo --duration`` does)."""
    if explicit:
        return  # the user set both; Scenario validation reports a mismatch
    duration = float(data["duration_s"])
    lo, hi = (float(v) for v in data["settle_window_s"])
    hi = min(hi, duration)
    lo = lo if lo < hi else 0.0
    data["settle_window_s"] = [lo, hi]


def _like(current: Any, value: Any, key: str) -> Any:
    """``value`` checked against the type of the field's current value."""
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ScenarioError(f"{key} must be true or false, got {value!r}")
        return value
    if _is_number(current):
        return _numbers(value, 1, key)[0]
    if isinstance(current, (list, tuple)):
        return _numbers(value, len(current), key)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise ScenarioError(f"{key} must be a string, got {value!r}")
        return value
    return value
