"""The stored outer-loop model u -> q that MPC predicts with (``outer_loop.model.npz``).

It is identified on the nominal arm at synthesis (``python -m testbed synthesize``) and stored
beside the synthesized controllers as plain arrays (no pickles); the MPC reads it.
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from testbed.arm.types import Array
from testbed.errors import ControllerError

#: File name of the stored prediction model, beside the synthesized controllers.
PREDICTION_MODEL_FILE = "outer_loop.model.npz"
#: File name of the torque level's acceleration model a -> q (``mpc_torque``), in its regime's
#: folder (written by :mod:`testbed.design.torque.synthesis`).
ACCELERATION_MODEL_FILE = "acceleration.model.npz"
_MODEL_KEYS = ("A", "B", "C", "D", "dt")

def save_prediction_model(sys: control.StateSpace, path: str | Path) -> Path:
    """Store the outer-loop model u -> q (``A, B, C, D, dt`` in an ``.npz``, no pickles)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    a, b, c, d = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    np.savez(path, A=a, B=b, C=c, D=d, dt=np.float64(sys.dt))
    return path


def load_prediction_model(path: str | Path) -> control.StateSpace:
    """The stored outer-loop model, checked: x = [x_s (3); q (3)], u (3), 1 ms, finite.

    Raises
    ------
    ControllerError
        If the file is missing, damaged, of the wrong shape or not finite.

    """
    path = Path(path)
    if not path.is_file():
        raise ControllerError(f"MPC prediction model {str(path)!r} does not exist; run "
                              "`python -m testbed synthesize`")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _MODEL_KEYS if k not in data.files]
            if missing:
                raise ControllerError(f"{path}: missing arrays {missing}; expected {_MODEL_KEYS}")
            a, b, c, d = (np.asarray(data[k], dtype=float) for k in "ABCD")
            dt = float(data["dt"])
    except (OSError, ValueError, EOFError) as exc:
        raise ControllerError(f"{path}: not a readable .npz model ({exc})") from None
    shapes = (a.shape, b.shape, c.shape, d.shape)
    if shapes != ((6, 6), (6, 3), (3, 6), (3, 3)):
        raise ControllerError(f"{path}: expected A (6, 6), B (6, 3), C (3, 6), D (3, 3); got "
                              f"{shapes}")
    if not all(np.all(np.isfinite(m)) for m in (a, b, c, d)) or not dt > 0:
        raise ControllerError(f"{path}: the model must be finite with dt > 0, got dt = {dt}")
    return control.ss(a, b, c, d, dt)


def checked_model(sys: control.StateSpace, dt: float) -> tuple[Array, Array, Array]:
    """(A, B, C) of an outer-loop model the MPC can predict with at control period ``dt`` [s].

    Raises
    ------
    ControllerError
        Not x = [x_s (3); q (3)] with C = [0 I], or another sample time.

    """
    a, b, c = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    if a.shape != (6, 6) or b.shape != (6, 3) or c.shape != (3, 6):
        raise ControllerError(f"MPC needs a (6, 6, 3) model, got A{a.shape} B{b.shape}")
    if sys.dt is None or not np.isclose(float(sys.dt), dt):
        raise ControllerError(f"model dt {sys.dt} != control period {dt} s")
    if not np.allclose(c, np.hstack([np.zeros((3, 3)), np.eye(3)])):
        raise ControllerError("MPC needs x = [x_s; q], C = [0 I] (the identified outer loop)")
    return a, b, c
