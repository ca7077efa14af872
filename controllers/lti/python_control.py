"""Bring your own controller: python-control state spaces into :class:`LTISpec`, and back to disk.

:func:`from_statespace` turns a python-control ``StateSpace`` (or any LTI object with ``A, B,
C, D`` and ``dt``) into a checked :class:`controllers.lti.spec.LTISpec`; :func:`save_lti` writes
it as our ``NAME.npz`` + ``NAME.json`` pair, which ``--controller path/NAME.npz`` then runs.
MATLAB files (``K.mat`` + ``K.toml``) are read by :mod:`controllers.lti.matlab` through the same
:func:`spec_from_matrices`, so both imports check exactly what :func:`load_lti` checks for our
own files (shapes against the input groups, finite entries, stability, the period).

Time base (python-control's ``dt``, MATLAB's ``Ts``):

- ``dt > 0``: discrete; it must equal the testbed's control period (1 ms), else refused;
- ``dt = 0``: continuous; discretized at the control period with ``method`` (default
  ``"bilinear"``, Tustin without prewarping, as our own synthesis does:
  ``control.sample_system``), or refused when ``require_discrete=True``;
- ``dt = True`` / ``None`` (discrete or unknown, no period): refused, the period is required.

The controller's inputs are the measurement groups of :data:`controllers.measurements
.MEASUREMENTS` in the order of B's and D's columns (for example ``["tracking_error"]``: the
three signals q_d - q [rad]); its three outputs are joint velocity commands [rad/s]
(``command_level="velocity"``) or torques [N m] (``"torque"``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import control
import numpy as np

from controllers.lti.spec import LTISpec
from controllers.measurements import MEASUREMENTS
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError

#: Discretization methods of :func:`discretize` (python-control's names; "tustin" = "bilinear").
METHODS = ("bilinear", "tustin", "zoh", "euler", "backward_diff")
#: The default: Tustin, as ``testbed/design/velocity/designs.py`` discretizes the synthesized
#designs.
DEFAULT_METHOD = "bilinear"
#: Units of the three commands per command level.
OUTPUT_UNITS: dict[str, str] = {"velocity": "rad/s", "torque": "N m"}
_DT_TOL_S = 1e-12


def input_units(inputs: Sequence[str]) -> list[str]:
    """The unit of every input signal of the groups ``inputs``, in column order."""
    return [MEASUREMENTS[g].units for g in inputs if g in MEASUREMENTS
            for _ in range(MEASUREMENTS[g].size)]


def _check_units(source: str, inputs: Sequence[str], command_level: str,
                 stated_in: Sequence[str] | None, stated_out: Sequence[str] | None) -> None:
    """Refuse stated units that disagree with the groups' units or the command level's."""
    if stated_in is not None:
        expected = input_units(inputs)
        if list(stated_in) != expected:
            raise ControllerError(f"{source}: input_units {list(stated_in)} do not match the "
                                  f"input groups {list(inputs)}, which take {expected}")
    if stated_out is not None and command_level in OUTPUT_UNITS:
        expected = [OUTPUT_UNITS[command_level]] * 3
        if list(stated_out) != expected:
            raise ControllerError(f"{source}: output_units {list(stated_out)} do not match "
                                  f"command_level {command_level!r}, which commands {expected}")


def discretize(mats: Mapping[str, Array], dt: float, method: str,
               source: str) -> dict[str, Array]:
    """A continuous (A, B, C, D) sampled at ``dt`` [s] with ``method`` (``control.sample_system``).

    Raises
    ------
    ControllerError
        On an unknown method.

    """
    if method not in METHODS:
        raise ControllerError(f"{source}: unknown discretization method {method!r}; valid: "
                              f"{', '.join(METHODS)}")
    sysc = control.ss(mats["A"], mats["B"], mats["C"], mats["D"], 0)
    sysd = control.sample_system(sysc, dt, method="bilinear" if method == "tustin" else method)
    return {k: np.asarray(getattr(sysd, k), dtype=float) for k in "ABCD"}


def _real_matrices(mats: Mapping[str, Any], source: str, p: int) -> dict[str, Array]:
    """A, B, C, D as finite float matrices; a static gain (empty A) gets (0, p), (3, 0) B, C."""
    arrays = {}
    for key in "ABCD":
        arr = np.asarray(mats[key])
        if arr.dtype.kind not in "biuf" or arr.ndim > 2:
            raise ControllerError(f"{source}: {key} must be a real 2-D matrix, got "
                                  f"{arr.dtype} of shape {arr.shape}")
        arrays[key] = np.atleast_2d(arr.astype(float)) if arr.size else arr.astype(float)
        if not np.all(np.isfinite(arrays[key])):
            raise ControllerError(f"{source}: {key} contains NaN or inf")
    if arrays["A"].size == 0:  # a static gain: MATLAB stores A, B, C as empty matrices
        arrays.update(A=np.zeros((0, 0)), B=np.zeros((0, p)), C=np.zeros((3, 0)))
    return arrays


def spec_from_matrices(
    mats: Mapping[str, Any], ts: float | None, *, source: str, name: str,
    command_level: CommandLevel | str, inputs: Sequence[str], feedforward: str | None = None,
    input_params: Mapping[str, Mapping[str, float]] | None = None,
    units_in: Sequence[str] | None = None, units_out: Sequence[str] | None = None,
    method: str = DEFAULT_METHOD, require_discrete: bool = False, dt: float = CONTROL_PERIOD_S,
    ts_name: str = "dt", regime: str | None = None,
) -> LTISpec:
    """The checked spec of matrices ``mats`` with sample time ``ts`` [s] (0: continuous).

    Every import goes through here. ``ts`` None means "not given" (continuous, as MATLAB's
    ``Ts = 0``); ``ts_name`` is how the caller's format calls it (``dt``, ``Ts``). Errors
    start with ``source`` (the file or object). ``regime`` is the regime the design is for
    (``docs/regimes.md``; None: ``"paper"``, as for our own files without one).

    Raises
    ------
    ControllerError
        Non-numeric or non-finite matrices, a continuous system where ``require_discrete``, a
        sample time other than ``dt``, an unknown method or group, shapes that do not fit the
        input groups, units that disagree with them, or an unstable A.

    """
    inputs = tuple(inputs)
    arrays = _real_matrices(mats, source, sum(MEASUREMENTS[g].size for g in inputs
                                              if g in MEASUREMENTS))
    continuous = ts is None or ts == 0
    if continuous and require_discrete:
        raise ControllerError(f"{source}: continuous-time ({ts_name} = {ts!r}) but a discrete "
                              f"controller is required; give {ts_name} = {dt} s")
    if ts is not None and not continuous and not np.isclose(ts, dt, rtol=0, atol=_DT_TOL_S):
        raise ControllerError(f"{source}: sample time {ts_name} = {ts} s, the testbed's "
                              f"control period is {dt} s; resample it (MATLAB: d2d(K, {dt})) "
                              "or give the continuous-time controller")
    _check_units(source, inputs, str(command_level), units_in, units_out)
    how = f"{method} at {dt} s" if continuous else "as given (discrete)"
    fields = dict(
        dt=float(dt), name=name, command_level=command_level, inputs=inputs,
        feedforward=feedforward,
        input_params={g: dict(v) for g, v in (input_params or {}).items()},
        metadata={"plant_hash": None,
                  "synthesis": {"imported_from": source, "discretization": how},
                  **({"regime": regime} if regime else {})},
    )
    try:
        if continuous:
            # LTISpec's own shape, group and finiteness checks before sampling, on a stable
            # stand-in A of the same shape (stability is judged on the discretized A)
            a = arrays["A"]
            square = a.ndim == 2 and a.shape[0] == a.shape[1]
            LTISpec(A=np.zeros(a.shape) if square else a, B=arrays["B"], C=arrays["C"],
                    D=arrays["D"], **fields)  # type: ignore[arg-type]
            arrays = discretize(arrays, dt, method, source)
        return LTISpec(A=arrays["A"], B=arrays["B"], C=arrays["C"], D=arrays["D"],
                       **fields)  # type: ignore[arg-type]
    except ControllerError as exc:
        message = str(exc) + (f" (after sampling: {how})" if continuous else "")
        raise ControllerError(message if message.startswith(source) else
                              f"{source}: {message}") from None


def _timebase(sys: Any, source: str) -> float:
    """python-control's ``dt`` as a sample time [s]: 0 continuous, > 0 discrete."""
    dt = getattr(sys, "dt", None)
    if dt is True or dt is None:
        raise ControllerError(f"{source}: discrete-time with no sampling period (dt = {dt!r}); "
                              f"build it with dt = {CONTROL_PERIOD_S}")
    value = float(dt)
    if not (np.isfinite(value) and value >= 0):
        raise ControllerError(f"{source}: dt must be 0 (continuous) or a period > 0 [s], "
                              f"got {dt!r}")
    return value


def from_statespace(
    sys: Any, *, command_level: CommandLevel | str, inputs: Sequence[str],
    name: str | None = None, feedforward: str | None = None,
    input_params: Mapping[str, Mapping[str, float]] | None = None,
    method: str = DEFAULT_METHOD, require_discrete: bool = False, regime: str | None = None,
) -> LTISpec:
    """A python-control state space as a checked :class:`LTISpec` at the control period.

    Parameters
    ----------
    sys : control.StateSpace (or control.TransferFunction, converted with ``control.ss``)
        The controller: ``len(inputs)`` groups of signals in, three commands out.
    command_level : {"velocity", "torque"}
        Its outputs: joint velocity commands [rad/s] or joint torques [N m].
    inputs : sequence of str
        Measurement groups in the order of B's columns (``controllers.measurements``).
    name : str, optional
        Controller name (default ``sys.name``).
    feedforward : str, optional
        A pure-reference group added to the output (e.g. ``"reference_velocity"``).
    input_params : dict, optional
        Parameters of groups that need them (``{"safety_signal": {"activation_m": 0.05}}``).
    method : str
        How a continuous ``sys`` is discretized at the 1 ms period (:data:`METHODS`).
    require_discrete : bool
        Refuse a continuous ``sys`` instead of discretizing it.
    regime : str, optional
        The regime the design is for (``docs/regimes.md``; default ``"paper"``).

    Raises
    ------
    ControllerError
        Not a state space, or any check of :func:`spec_from_matrices` failed.

    """
    label = getattr(sys, "name", None) or type(sys).__name__
    source = f"state space {label!r}"
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not all(hasattr(sys, k) for k in "ABCD"):
        raise ControllerError(f"{source}: expected a control.StateSpace (A, B, C, D, dt), "
                              f"got {type(sys).__name__}")
    mats = {k: np.asarray(getattr(sys, k)) for k in "ABCD"}
    return spec_from_matrices(
        mats, _timebase(sys, source), source=source, name=name or str(label),
        command_level=command_level, inputs=inputs, feedforward=feedforward,
        input_params=input_params, method=method, require_discrete=require_discrete,
        regime=regime,
    )


def save_lti(spec: LTISpec, path: str | Path) -> tuple[Path, Path]:
    """Write ``spec`` as ``path.npz`` + ``path.json`` (our format); returns both paths.

    ``--controller path.npz`` (``make_controller``) loads the pair back with every check.
    """
    return spec.save(path)
