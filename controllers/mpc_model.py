"""The MPC's parts: the stored outer-loop model u -> q, its predictions, the cost and the QP.

The model is identified on the nominal arm at synthesis (``python -m testbed synthesize``) and
stored beside the synthesized controllers; the MPC reads it, it never re-identifies.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import control
import numpy as np
from proxsuite import proxqp

from testbed.arm.types import Array
from testbed.errors import ControllerError

QP_EPS_ABS = 1e-7
#: Initial proximal step of the inequality multipliers: ProxQP's default (0.1) costs ~4
#: BCL mu updates per warm-started active step, 1e-4 one (measured: 21 -> 11 iterations).
QP_MU_IN = 1e-4
#: ProxQP outer / inner iteration caps: bound the time of a hopeless (infeasible) step.
QP_MAX_ITER, QP_MAX_ITER_IN = 15, 50
#: File name of the stored prediction model, beside the synthesized controllers.
PREDICTION_MODEL_FILE = "outer_loop.model.npz"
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


def prediction_matrices(a: Array, b: Array, c: Array, n_p: int, n_c: int) -> tuple[Array, Array]:
    """(Phi, G) with Q = Phi x0 + G U the stacked outputs q_1..q_Np, inputs held after Nc.

    Shapes: Phi (ny Np, nx), G (ny Np, nu Nc).
    """
    nx, nu = b.shape
    ny = c.shape[0]
    phi = np.zeros((ny * n_p, nx))
    gam = np.zeros((ny * n_p, nu * n_c))
    a_pow = np.eye(nx)
    impulse = [c @ np.linalg.matrix_power(a, i) @ b for i in range(n_p)]  # C A^i B
    for j in range(1, n_p + 1):
        a_pow = a @ a_pow
        phi[ny * (j - 1) : ny * j] = c @ a_pow
        for i in range(j):  # u_i acts on q_j through C A^(j-1-i) B
            col = min(i, n_c - 1)
            gam[ny * (j - 1) : ny * j, nu * col : nu * (col + 1)] += impulse[j - 1 - i]
    return phi, gam


def cost_matrices(phi: Array, gmat: Array, n_p: int, n_c: int,
                  weights: tuple[float, float, float]) -> tuple[Array, ...]:
    """The MPC cost as a QP: Hessian and the gradient's coefficient matrices.

    With U the Nc held inputs, the gradient is ``g = Kx x0 - Kr r - Kv v - Kp u_prev`` for the
    stacked reference positions r [rad], velocities v [rad/s] and the last command u_prev.

    Returns
    -------
    hess, kx, kr, kv, kp : arrays
        ``2 (G^T Q G + R M^T M + S D^T D)`` and the four coefficient matrices.

    """
    n = 3 * n_c
    hold = np.zeros((3 * n_p, n))  # M: held inputs u_0..u_{Np-1} from U
    for j in range(n_p):
        hold[3 * j : 3 * j + 3, 3 * min(j, n_c - 1) : 3 * min(j, n_c - 1) + 3] = np.eye(3)
    diff = np.eye(n) - np.eye(n, k=-3)  # rows u_j - u_{j-1}; u_{-1} enters g
    qw, rw, sw = weights
    gq = qw * gmat.T
    hess = 2.0 * (gq @ gmat + rw * hold.T @ hold + sw * diff.T @ diff)
    return hess, 2.0 * gq @ phi, 2.0 * gq, 2.0 * rw * hold.T, 2.0 * sw * diff.T[:, :3]


def dense_qp(h: Array, c: Array, lo: Array, up: Array) -> Any:
    """A dense ProxQP with inequality rows only (no box: its duals cannot be warm-started)."""
    qp = proxqp.dense.QP(h.shape[0], 0, c.shape[0], False, proxqp.dense.HessianType.Dense,
                         proxqp.dense.DenseBackend.PrimalDualLDLT)
    qp.settings.eps_abs, qp.settings.eps_rel = QP_EPS_ABS, 0.0
    qp.settings.check_duality_gap = True
    qp.settings.eps_duality_gap_abs, qp.settings.eps_duality_gap_rel = 1e-6, 0.0
    qp.settings.max_iter, qp.settings.max_iter_in = QP_MAX_ITER, QP_MAX_ITER_IN
    qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
    qp.settings.verbose, qp.settings.compute_timings = False, False
    qp.init(h, np.zeros(h.shape[0]), None, None, c, lo, up, True, None, None, QP_MU_IN)
    return qp
