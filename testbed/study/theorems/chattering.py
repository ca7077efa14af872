"""Theorem 2's chattering, measured: abrupt reversals of the command and its high-frequency power.

Theorem 2 claims TV(u) < infinity and "no chattering". Every sampled command has a finite TV,
so the claim is checked by what chattering *is*: a command that switches back and forth
abruptly, with its power at high frequency. Two measures over a stretch of the command
u (N, m) sampled at the control period dt (1 ms: ``testbed.arm.model.CONTROL_PERIOD_S``):

- **switches** per component: an increment is *significant* when |u_{k+1} - u_k| / dt exceeds
  :data:`RATE_THRESHOLD` of the command level (velocity: 10 rad/s^2, above every acceleration
  of the reference, 0.68 rad/s^2 on the 6 s lap and 6.1 on the 2 s lap; torque: 1000 N m/s,
  1 N m in one control period). The significant increments' signs, in order, fall into runs
  of one sign: the number of runs is the switches (a step: 1; a square wave with n edges: n;
  a sine whose rate stays below the threshold: 0), and **reversals** = switches - 1 are the
  abrupt sign changes of du/dt.
- **high-frequency fraction**: the share of the command's power (linearly detrended, Hann
  window, DC excluded) above :data:`CUTOFF_HZ` = 50 Hz, a twentieth of the 1 kHz control rate
  and just above the servo's fastest mode (319 rad/s = 51 Hz): what a designed response of the
  closed loop does not reach.

A command is **chattering-free** when no component reverses more than
:data:`MAX_REVERSALS` times (one on-off-on of a safety mechanism) and the high-frequency
fraction is at most :data:`MAX_HF_FRACTION` (5 %: a single jump in a 1.5 s window already puts
1.4 % of its power above 50 Hz, its 1/f^2 tail; a chattering command puts most of it there).
The thresholds come from the reference's rates and the loop's bandwidth, not from the designs'
numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.signal import detrend

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.types import Array

#: |du/dt| above which an increment is significant, per command level [rad/s^2 | N m/s].
RATE_THRESHOLD: dict[str, float] = {"velocity": 10.0, "torque": 1000.0}
#: Units of the rate threshold, per command level.
RATE_UNIT: dict[str, str] = {"velocity": "rad/s^2", "torque": "N m/s"}
#: Cutoff of the high-frequency fraction [Hz].
CUTOFF_HZ = 50.0
#: Most reversals of one component a chattering-free command has.
MAX_REVERSALS = 2
#: Largest high-frequency power fraction of a chattering-free command: one jump in a 1.5 s
#: window already puts about 1.4 % of its power above 50 Hz (a 1/f^2 tail); chattering most.
MAX_HF_FRACTION = 0.05


@dataclass(frozen=True)
class ChatterMeasure:
    """The chattering measures of one stretch of command (per component, and the verdict)."""

    switches: tuple[int, ...]
    reversals: tuple[int, ...]
    hf_fraction: float
    rate_threshold: float
    rate_unit: str
    cutoff_hz: float
    samples: int

    @property
    def chattering_free(self) -> bool:
        """No component reverses more than :data:`MAX_REVERSALS` times, little HF power."""
        return max(self.reversals, default=0) <= MAX_REVERSALS \
            and self.hf_fraction <= MAX_HF_FRACTION

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready), the verdict included."""
        return asdict(self) | {"switches": list(self.switches),
                               "reversals": list(self.reversals),
                               "chattering_free": self.chattering_free}


def switches(u: Array, threshold: float, dt: float = CONTROL_PERIOD_S) -> int:
    """Runs of one sign among the significant increments (|du| / dt > threshold) of u (N,)."""
    du = np.diff(np.asarray(u, dtype=float))
    signs = np.sign(du[np.abs(du) > threshold * dt])
    return 0 if signs.size == 0 else 1 + int(np.count_nonzero(signs[1:] != signs[:-1]))


def high_frequency_fraction(u: Array, cutoff_hz: float = CUTOFF_HZ,
                            dt: float = CONTROL_PERIOD_S) -> float:
    """The power of u (N,) or (N, m) above ``cutoff_hz``, over all but DC (0 for a flat line)."""
    x = np.asarray(u, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    if x.shape[0] < 4:
        return 0.0
    rest = detrend(x, axis=0, type="linear")
    if np.max(np.abs(rest)) <= 1e-12 * max(1.0, float(np.max(np.abs(x)))):
        return 0.0  # a line (a constant, a ramp): rounding is all that is left
    power = np.abs(np.fft.rfft(rest * np.hanning(x.shape[0])[:, None], axis=0)) ** 2
    f = np.fft.rfftfreq(x.shape[0], dt)
    return float(power[f > cutoff_hz].sum() / power[f > 0].sum())


def chattering(u: Array, level: str = "velocity", *, threshold: float | None = None,
               cutoff_hz: float = CUTOFF_HZ, dt: float = CONTROL_PERIOD_S) -> ChatterMeasure:
    """The :class:`ChatterMeasure` of a command u (N,) or (N, m).

    Parameters
    ----------
    u : array
        The command, one row per control step.
    level : {"velocity", "torque"}
        Its command level: picks the rate threshold and its unit.
    threshold : float, optional
        Override of the rate threshold [unit of u per second].
    cutoff_hz : float
        Cutoff of the high-frequency fraction [Hz].
    dt : float
        Sample period [s].

    """
    x = np.asarray(u, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    thr = RATE_THRESHOLD[level] if threshold is None else float(threshold)
    runs = tuple(switches(x[:, j], thr, dt) for j in range(x.shape[1]))
    return ChatterMeasure(switches=runs, reversals=tuple(max(r - 1, 0) for r in runs),
                          hf_fraction=high_frequency_fraction(x, cutoff_hz, dt),
                          rate_threshold=thr, rate_unit=RATE_UNIT.get(level, "?"),
                          cutoff_hz=float(cutoff_hz), samples=int(x.shape[0]))
