"""Anti-windup of a cascade's nominal controller: what a safety filter hands back to it.

While the CBF filter holds the command away from the nominal controller's u_c, a controller with
slow (integrator-like) modes winds up: ``mu`` has poles at -0.1 rad/s and keeps pushing for
seconds after the obstacle (``mu_cbf``, the paper's cascade). Two remedies, chosen by
``CBFFilter(anti_windup=...)``:

``"back_calculation"`` (Hanus conditioning)
    :meth:`controllers.lti.executor.LTIController.back_calculate`: the nominal's next state is the
    one the error that would have produced the applied command gives. The state no longer
    integrates what the filter removes, but it is driven by the held command, and after the
    release it unloads through the controller's zeros (-1.45 to -2.16 rad/s for ``mu``): on
    `nominal` the error is 1.21 mm 0.5 s after the release, under 1 mm from 0.58 s.

``"model_recovery"`` (Teel and Kapoor's model recovery anti-windup; ``mu_cbf_aw``)
    A model of the deviation the filter causes, xi = q - q_u [rad], the measured position
    minus the position of the *unconstrained* plant the nominal believes it drives. With the
    servo closed the outer loop is qdot ~= u (the velocity designs' own model), so

        xi[k+1] = xi[k] + dt (u[k] - u_c[k]),

    the nominal controller is fed q - xi (it sees its own unconstrained loop and never winds
    up), and the filter is handed u_c - K xi, which steers the plant back onto the
    unconstrained trajectory once the filter lets go: xi decays as xi' = -K xi. K is the
    nominal's own error feedthrough D_e (``LTIController.error_feedthrough``; eigenvalues
    27-98 1/s for ``mu``): the deviation is corrected with the gain the controller applies to
    a fresh error. On `nominal` the error is 0.004 mm 0.5 s after the release; on `paper`
    (seeds 0-3, d_m = 1 cm) the RMSE is 15.77 mm against 16.04 mm with back-calculation
    (tests/controllers/safety/test_antiwindup.py, docs/baselines.md).
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np

from controllers.base import Controller, Observation
from controllers.batched import BatchPolicy
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: The anti-windup schemes of :class:`controllers.safety.cbf.filter.CBFFilter`.
AntiWindup = Literal["none", "back_calculation", "model_recovery"]
ANTI_WINDUP_SCHEMES: tuple[str, ...] = get_args(AntiWindup)


def check_scheme(scheme: str, nominal: Controller | BatchPolicy) -> Array | None:
    """Validate ``scheme`` for ``nominal``; the recovery gain K (3, 3) for model recovery.

    Raises
    ------
    ControllerError
        If the scheme is unknown, or ``nominal`` lacks what it needs (``back_calculate`` for
        back-calculation; ``error_feedthrough`` for model recovery).

    """
    if scheme not in ANTI_WINDUP_SCHEMES:
        raise ControllerError(f"anti_windup must be one of {ANTI_WINDUP_SCHEMES}, got {scheme!r}")
    if scheme == "back_calculation" and not callable(getattr(nominal, "back_calculate", None)):
        raise ControllerError(f"anti_windup: {nominal.name!r} has no back_calculate(u)")
    if scheme != "model_recovery":
        return None
    gain = getattr(nominal, "error_feedthrough", None)
    if gain is None:
        raise ControllerError(f"anti_windup='model_recovery': {nominal.name!r} has no "
                              "error_feedthrough (the gain from its tracking error to u)")
    gain = np.asarray(gain, dtype=float)
    if gain.shape != (3, 3) or not np.all(np.isfinite(gain)):
        raise ControllerError(f"{nominal.name}: error_feedthrough must be 3 x 3 and finite, got "
                              f"shape {gain.shape}")
    return gain


class ModelRecovery:
    """The deviation model xi [rad] of model recovery anti-windup, for one run or N at once.

    Parameters
    ----------
    gain : array (3, 3)
        K [1/s]: the filter is handed u_c - K xi.

    """

    def __init__(self, gain: Array) -> None:
        self.gain = np.asarray(gain, dtype=float)
        self.xi = np.zeros(3)
        self.dt = 0.0

    def reset(self, dt: float, n: int | None = None) -> None:
        """Zero the deviation: shape (3,) for one run, (n, 3) for n runs; period ``dt`` [s]."""
        self.xi = np.zeros(3) if n is None else np.zeros((n, 3))
        self.dt = float(dt)

    def observed(self, obs: Observation) -> Observation:
        """``obs`` as the nominal should see it: the unconstrained plant's q - xi."""
        q = obs.q - self.xi
        return obs._replace(q=q, state=np.concatenate([q, obs.state[3:]]))

    def observed_states(self, meas: Array) -> Array:
        """Measured states (N, 6) with q - xi in the first three columns."""
        out = np.array(meas, dtype=float)
        out[:, :3] -= self.xi
        return out

    def command(self, u_c: Array) -> Array:
        """The command handed to the filter, u_c - K xi [rad/s]."""
        return np.asarray(u_c - self.xi @ self.gain.T, dtype=float)

    def advance(self, u: Array, u_c: Array) -> None:
        """Xi += dt (u - u_c), with ``u`` the command sent and ``u_c`` the nominal's [rad/s]."""
        self.xi = self.xi + self.dt * (u - u_c)
