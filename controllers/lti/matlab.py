"""MATLAB controllers: ``K.mat`` (the matrices) plus ``K.toml`` (what they connect to).

Variable convention of ``K.mat`` (MATLAB v5/v7 format, read with ``scipy.io.loadmat`` only:
no pickles, no MATLAB objects):

- top-level variables ``A``, ``B``, ``C``, ``D`` (real matrices) and ``Ts`` (sample time
  [s]), as ``[A, B, C, D, Ts] = ssdata(K); save K.mat A B C D Ts`` writes them;
- or one struct with those fields, ``S = struct('A', A, 'B', B, 'C', C, 'D', D, 'Ts', Ts);
  save K.mat S`` (name it with ``variable = "S"`` when the file holds several structs).

``Ts`` as in MATLAB: ``Ts > 0`` discrete (it must be the testbed's 1 ms period), ``Ts = 0``
(or no ``Ts``) continuous, discretized at 1 ms by ``discretize`` (default Tustin) unless
``require_discrete = true``; ``Ts = -1`` (unspecified period) is refused. An ``ss`` object
saved as such (``save K.mat K``) is a MATLAB object scipy cannot read: save its matrices.

The sidecar ``K.toml`` (next to ``K.mat``; keyword arguments of :func:`load_mat` override it)::

    command_level = "velocity"          # required: outputs in rad/s ("torque": N m)
    inputs = ["tracking_error"]         # required: measurement groups, B's column order
    name = "my_hinf"                    # default: the file's stem
    feedforward = "reference_velocity"  # optional pure-reference group added to the output
    input_units = ["rad", "rad", "rad"] # optional: checked against the groups' units
    output_units = ["rad/s", "rad/s", "rad/s"]  # optional: checked against command_level
    discretize = "bilinear"             # method for a continuous file (lti_import.METHODS)
    require_discrete = false            # true: refuse a continuous file
    dt = 0.001                          # optional: checked against Ts
    variable = "S"                      # optional: the struct holding A, B, C, D, Ts
    regime = "paper"                    # optional: the regime it is for (docs/regimes.md)
    [input_params.safety_signal]        # parameters of groups that need them
    activation_m = 0.05                 # the safety knob h_act: finite, in (0, 0.5] m

Every value is checked as a stored sidecar's is (:mod:`controllers.lti.sidecar`): the right
type, finite, in range (``activation_m = -5`` or ``nan`` is refused, naming the file).
"""

from __future__ import annotations

import math
import tomllib
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from controllers.lti.python_control import DEFAULT_METHOD, spec_from_matrices
from controllers.lti.sidecar import check_input_params
from controllers.lti.spec import LTISpec
from controllers.measurements import MEASUREMENTS
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.errors import ControllerError

#: Keys a sidecar may hold, and the type each must have.
SIDECAR_KEYS: dict[str, type | tuple[type, ...]] = {
    "name": str, "command_level": str, "inputs": list, "feedforward": str,
    "input_units": list, "output_units": list, "input_params": dict, "discretize": str,
    "require_discrete": bool, "dt": (int, float), "variable": str, "regime": str,
}
REQUIRED_KEYS = ("command_level", "inputs")
MATRICES = ("A", "B", "C", "D")


def sidecar_path(path: str | Path) -> Path:
    """``K.toml`` beside ``K.mat``."""
    return Path(path).with_suffix(".toml")


def read_sidecar(side: Path) -> dict[str, Any]:
    """The TOML sidecar as a dict of known keys with the right types."""
    try:
        meta = tomllib.loads(side.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ControllerError(f"{side}: sidecar is not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ControllerError(f"{side}: sidecar is not valid TOML: {exc}") from None
    unknown = sorted(set(meta) - set(SIDECAR_KEYS))
    if unknown:
        raise ControllerError(f"{side}: unknown sidecar keys {unknown}; valid: "
                              f"{', '.join(SIDECAR_KEYS)}")
    for key, value in meta.items():
        kind = SIDECAR_KEYS[key]
        if not isinstance(value, kind) or (kind == (int, float) and isinstance(value, bool)):
            raise ControllerError(f"{side}: {key} must be of type "
                                  f"{getattr(kind, '__name__', 'number')}, got {value!r}")
    for key in ("inputs", "input_units", "output_units"):
        if key in meta and not all(isinstance(v, str) for v in meta[key]):
            raise ControllerError(f"{side}: {key} must be a list of strings, got {meta[key]!r}")
    for group, params in meta.get("input_params", {}).items():
        if not isinstance(params, dict) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in params.values()):
            raise ControllerError(f"{side}: input_params.{group} must be a table of numbers, "
                                  f"got {params!r}")
    # the values as a stored sidecar's (controllers/lti/sidecar.py): activation_m by the knob's
    # rule, every other number finite; the spec checks them again when it is built
    check_input_params(meta.get("input_params", {}),
                       {g: m.params for g, m in MEASUREMENTS.items()}, str(side))
    for key in ("name", "feedforward", "regime", "variable", "discretize"):
        if key in meta and not meta[key].strip():
            raise ControllerError(f"{side}: {key} must be a non-empty string, got {meta[key]!r}")
    dt = meta.get("dt")
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise ControllerError(f"{side}: dt must be a positive number of seconds, got {dt!r}")
    return meta


def _loadmat(path: Path) -> dict[str, Any]:
    """The file's variables (``scipy.io.loadmat``: MATLAB v4/v5/v7 files, no pickles)."""
    try:
        data = scipy.io.loadmat(str(path), squeeze_me=False, struct_as_record=True)
    except NotImplementedError:  # v7.3 is HDF5
        raise ControllerError(f"{path}: a MATLAB v7.3 (HDF5) file; save it as v7: "
                              "save K.mat A B C D Ts -v7") from None
    except (ValueError, TypeError, OSError, EOFError, zlib.error, IndexError,
            scipy.io.matlab.MatReadError) as exc:  # MatReadError: an empty or truncated file
        reason = str(exc) or type(exc).__name__
        raise ControllerError(f"{path}: not a readable MATLAB .mat file ({reason})") from None
    return {k: v for k, v in data.items() if not k.startswith("__")}


def _from_struct(path: Path, data: dict[str, Any], variable: str | None) -> dict[str, Any]:
    """The fields of the struct holding the matrices (the only one, or ``variable``)."""
    structs = {k: v for k, v in data.items() if isinstance(v, np.ndarray)
               and v.dtype.names is not None and not isinstance(v, scipy.io.matlab.MatlabOpaque)}
    if variable is not None:
        if variable not in data:
            raise ControllerError(f"{path}: no variable {variable!r}; the file has "
                                  f"{sorted(data)}")
        structs = {variable: data[variable]} if variable in structs else {}
        if not structs:
            raise ControllerError(f"{path}: variable {variable!r} is not a struct")
    if len(structs) != 1:
        raise ControllerError(
            f"{path}: expected variables A, B, C, D (and Ts) or one struct with those fields; "
            f"the file has {sorted(data) or 'no variables'}"
            + (" (name the struct with variable = ...)" if structs else "")
        )
    (name, struct), = structs.items()
    if struct.size != 1:
        raise ControllerError(f"{path}: struct {name!r} must be 1 x 1, got {struct.shape}")
    names = struct.dtype.names or ()
    return {f: struct[f].flat[0] for f in names}


def read_mat(path: str | Path, variable: str | None = None) -> tuple[dict[str, Any], float | None]:
    """``({A, B, C, D}, Ts)`` of a ``.mat`` file (module docstring); Ts None if absent.

    Raises
    ------
    ControllerError
        An unreadable file, a MATLAB object, missing matrices, or a bad ``Ts``.

    """
    path = Path(path)
    if not path.is_file():
        raise ControllerError(f"controller file {str(path)!r} does not exist")
    data = _loadmat(path)
    opaque = sorted(k for k, v in data.items() if isinstance(v, scipy.io.matlab.MatlabOpaque))
    fields = data if variable is None and all(k in data for k in MATRICES) else None
    if fields is None:
        try:
            fields = _from_struct(path, data, variable)
        except ControllerError:
            if opaque:
                raise ControllerError(
                    f"{path}: {opaque} are MATLAB objects, which cannot be read; save the "
                    "matrices: [A, B, C, D, Ts] = ssdata(K); save K.mat A B C D Ts") from None
            raise
    missing = [k for k in MATRICES if k not in fields]
    if missing:
        raise ControllerError(f"{path}: missing variables {missing}; expected A, B, C, D "
                              f"(and Ts), the file has {sorted(fields)}")
    ts = None
    if "Ts" in fields:
        raw = np.asarray(fields["Ts"])
        if raw.size != 1 or raw.dtype.kind not in "biuf" or not np.isfinite(raw).all():
            raise ControllerError(f"{path}: Ts must be one number [s], got {raw!r}")
        ts = float(raw.flat[0])
        if ts < 0:
            raise ControllerError(f"{path}: Ts = {ts:g} (unspecified sample time); save the "
                                  f"sample time, Ts = {CONTROL_PERIOD_S} s")
    return {k: fields[k] for k in MATRICES}, ts


def load_mat(path: str | Path, *, sidecar: str | Path | None = None, **flags: Any) -> LTISpec:
    """Load ``K.mat`` with its sidecar ``K.toml`` (module docstring) as a checked spec.

    Parameters
    ----------
    path : str or Path
        The ``.mat`` file.
    sidecar : str or Path, optional
        The TOML sidecar (default ``K.toml`` beside ``K.mat``; optional when ``flags`` give
        ``command_level`` and ``inputs``).
    **flags
        Sidecar keys (:data:`SIDECAR_KEYS`) that override the file's; None values are ignored.

    Raises
    ------
    ControllerError
        A missing file or sidecar key, or any check of
        :func:`controllers.lti.python_control.spec_from_matrices` (the errors name the file).

    """
    path = Path(path)
    if not path.is_file():
        raise ControllerError(f"controller file {str(path)!r} does not exist")
    side = Path(sidecar) if sidecar is not None else sidecar_path(path)
    meta = read_sidecar(side) if side.is_file() else {}
    given = {k: v for k, v in flags.items() if v is not None}
    unknown = sorted(set(given) - set(SIDECAR_KEYS))
    if unknown:
        raise ControllerError(f"{path}: unknown options {unknown}; valid: "
                              f"{', '.join(SIDECAR_KEYS)}")
    meta.update(given)
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        where = f"sidecar {side}" if side.is_file() else f"no sidecar {side}"
        raise ControllerError(f"{path}: {where} and no flags for {missing}; expected a TOML "
                              'with command_level = "velocity" or "torque" and inputs = [...]')
    mats, ts = read_mat(path, meta.get("variable"))
    if "dt" in meta and ts is not None and ts > 0 and abs(float(meta["dt"]) - ts) > 1e-12:
        raise ControllerError(f"{path}: Ts = {ts} s in the .mat disagrees with dt = "
                              f"{meta['dt']} s in {side}")
    return spec_from_matrices(
        mats, ts, source=str(path), name=meta.get("name", path.stem),
        command_level=meta["command_level"], inputs=meta["inputs"],
        feedforward=meta.get("feedforward"), input_params=meta.get("input_params"),
        units_in=meta.get("input_units"), units_out=meta.get("output_units"),
        method=meta.get("discretize", DEFAULT_METHOD),
        require_discrete=bool(meta.get("require_discrete", False)), ts_name="Ts",
        regime=meta.get("regime"),
    )
