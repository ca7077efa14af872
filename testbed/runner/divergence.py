"""When a run of the lockstep loop stops: MuJoCo's bad-state warnings and the periodic checks.

Divergence ends a run early and is recorded, never raised: a MuJoCo warning (bad ctrl, qacc,
qvel or qpos) stops that plant at once and the run keeps the steps before it (never MuJoCo's
reset state), with the time of the step it failed in; a non-finite state, a joint speed above
:data:`RUNAWAY_SPEED`, a non-finite command, or a tracking error above
:data:`UNSTABLE_ERROR_M` (a loop that stopped tracking: "unstable") is checked every
:data:`CHECK_EVERY` steps. Failure times come from the step count, not from MuJoCo's clock.
:class:`Runs` keeps which runs of a batch go on, and why and when the others stopped.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from testbed.arm.kinematics import end_effector_offset
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array

#: Joint speed beyond which the run counts as diverged [rad/s].
RUNAWAY_SPEED = 50.0
#: End-effector tracking error beyond which the run counts as unstable [m]: four times the
#: largest error of any design on ``paper`` (about 7 cm, on the obstacle detour), and twice the
#: path's radius, so a loop still tracking never reaches it.
UNSTABLE_ERROR_M = 0.3
#: Steps between the state and command checks.
CHECK_EVERY = 10
#: MuJoCo warnings that end a run.
BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BAD = sorted(int(w) for w in BAD_WARNINGS)
if _BAD != list(range(_BAD[0], _BAD[0] + len(_BAD))):  # one slice of the counters: a cheap view
    raise ImportError(f"MuJoCo's bad-state warnings are not contiguous: {_BAD}")
#: The bad-state warnings as a slice of the warning counters (``Batch.warning[:, :, 1]``).
BAD_SLICE = slice(_BAD[0], _BAD[-1] + 1)


class Runs:
    """Which of N runs go on, and why and when the others stopped.

    Parameters
    ----------
    nsim : int
        Number of runs.
    n : int
        Steps of a full run.

    Attributes
    ----------
    active : array of bool (N,)
        The runs still going.
    ids : array of int32 or None
        Their indices, None while all are.
    n_active : int
        How many.
    k_run : array of int (N,)
        Steps each run keeps (n until it fails).
    failures : list of str or None
        Why each run stopped (None: it did not).

    """

    def __init__(self, nsim: int, n: int) -> None:
        self.active = np.ones(nsim, dtype=bool)
        self.ids: NDArray[np.int32] | None = None
        self.n_active = nsim
        self.k_run = np.full(nsim, n)
        self.failures: list[str | None] = [None] * nsim

    def watch(self, counts: Array) -> None:
        """Follow MuJoCo's warning counters, a live (N, warnings) view, from their values now."""
        self._bad = counts[:, BAD_SLICE]
        self.warned = self._bad.copy()
        self._warned_bytes = self.warned.tobytes()  # a sub-microsecond per-step comparison

    def warned_in(self, k: int, raised: Sequence[int]) -> bool:
        """End the runs whose bad-state counters rose in step k or whose rollout ``raised``.

        Returns whether the active set was recomputed (the caller resizes its buffers).
        """
        if not raised and self._bad.tobytes() == self._warned_bytes:
            return False
        rose = (self._bad > self.warned).any(axis=1) & self.active
        rose[list(raised)] = self.active[list(raised)]
        runs = np.flatnonzero(rose).tolist()
        t = k * CONTROL_PERIOD_S
        for i in runs:
            up = np.flatnonzero(self._bad[i] > self.warned[i])
            name = mujoco.mjtWarning(_BAD[int(up[0])]).name if up.size else "warning"
            self.failures[i] = f"MuJoCo warning {name} in the step at t = {t:.3f} s"
            self.k_run[i] = k
        self._deactivate(runs)
        return True

    def _deactivate(self, runs: Sequence[int]) -> None:
        self.active[list(runs)] = False
        ids = np.flatnonzero(self.active).astype(np.int32)
        self.ids, self.n_active = ids, int(ids.size)

    def check(self, k: int, qpos: Array, qvel: Array, u: Array, ref: Array) -> bool:
        """End the runs with a non-finite state or command, a runaway joint or lost tracking.

        Cheap on the healthy path (it runs every :data:`CHECK_EVERY` steps): a few whole-array
        reductions; the reasons are worked out only for the runs that fail.

        Parameters
        ----------
        k : int
            The step just taken.
        qpos, qvel : arrays (N, 3)
            Every run's state after it [rad, rad/s].
        u : array (steps, N, 3)
            The commands since the last check.
        ref : array (2,)
            The reference end-effector position after step k [m].

        Returns
        -------
        bool
            Whether some run ended (the active set was recomputed).

        """
        ids = self.ids
        if ids is not None:
            qpos, qvel, u = qpos[ids], qvel[ids], u[:, ids]
        u_ok = np.isfinite(u).all(axis=(0, 2))
        speed = np.abs(qvel).max(axis=1)
        error = end_effector_offset(qpos[:, 0], qpos[:, 1], qpos[:, 2], ref[0], ref[1], np.cos,
                                    np.sin, np.hypot)[2]
        bad = (~(speed <= RUNAWAY_SPEED) | ~np.isfinite(qpos).all(axis=1) | ~u_ok
               | ~(error <= UNSTABLE_ERROR_M))  # NaN compares False: bad
        if not bad.any():
            return False
        idx = np.flatnonzero(self.active) if ids is None else ids
        finite = np.asarray(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1))
        u_ok = np.asarray(u_ok)
        for j in np.flatnonzero(bad):
            self.failures[int(idx[j])] = failure_reason(k, bool(finite[j]), float(speed[j]),
                                                        bool(u_ok[j]), float(error[j]))
            self.k_run[int(idx[j])] = k + 1
        self._deactivate(idx[bad].tolist())
        return True


def failure_reason(k: int, finite: bool, speed: float, u_ok: bool, error: float) -> str:
    """Why a run failed the check after step k (the first reason that applies)."""
    t = (k + 1) * CONTROL_PERIOD_S
    if not finite:
        return f"non-finite state at t = {t:.3f} s"
    if speed > RUNAWAY_SPEED:
        return f"runaway joint speed {speed:.1f} rad/s > {RUNAWAY_SPEED} at t = {t:.3f} s"
    if not u_ok:
        return f"controller returned a non-finite command near t = {k * CONTROL_PERIOD_S:.3f} s"
    return f"unstable: tracking error {error:.3f} m > {UNSTABLE_ERROR_M} m at t = {t:.3f} s"
