"""Violation probability with its interval: plain Monte Carlo, and importance sampling.

A safety verdict is P(min h < 0) at a stated confidence level, not "zero violations on one
seed set". Plain Monte Carlo gives the exact (Clopper-Pearson) binomial interval, which cannot
resolve 1e-3 or below in 1000 runs. Importance sampling resolves it where the violations come
from the obstacle belief error, the input that decides them on ``paper``:

- The belief error of seed s is sigma z_s (:meth:`testbed.scenarios.Scenario.belief_draw`,
  z_s ~ N(0, I_2)). The *proposal* (mu, c) is the same scenario with its
  ``obstacle.belief_offset_m`` moved by sigma mu and its ``belief_error_std_m`` scaled by c, so
  its run s sees y_s = c z_s + mu: an ordinary, pinned, resumable campaign of another
  scenario.
- Its weight is the exact density ratio of target over proposal at y_s:
  w_s = phi(y_s) / (phi(z_s) / c^2) = c^2 exp((|z_s|^2 - |y_s|^2) / 2). The masses, the
  disturbance and the sensor noise come from their own streams, unchanged, so they need no
  weight.
- The estimate is the mean of w_s 1[violated_s] over the proposal's runs, with a normal
  (central-limit) interval on that mean and its effective sample size (sum w)^2 / sum w^2 over
  the violating runs.
- The proposal is found by the cross-entropy method on a separate seed set
  (:func:`cross_entropy_shift`): raise the elite level of min h step by step to 0, moving mu to
  the weighted mean of the elite draws. Its scale stays c = 1, a mean shift: the failure
  region is a crescent along the obstacle arc, and a proposal narrowed to the elite spread
  (c = 0.5, as the cross-entropy update of c gives) misses its arms. Measured on the ideal,
  whose P is exact: c = 0.5 reads 1.9e-4 [1.5, 2.2]e-4 at 17.5 mm against the exact 4.92e-4,
  a tight interval 2.6x too low; c = 1 reads 3.8e-4 [2.1, 5.6]e-4 (600 runs), and its
  intervals hold the exact value from 1e-2 to 7e-5 (``tests/study/test_rare.py``).
- For the belief-aware ideal the probability has a quadrature form
  (:func:`testbed.study.frontier.ideal.ideal_probability`):
  its violation is a function of z alone, monotone along each ray, so P is the mean over
  directions of the Gaussian ray tail exp(-r*(theta)^2 / 2).

Failed runs (diverged, no min h) count as violations, as everywhere in the frontier.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from testbed.arm.types import Array
from testbed.errors import TestbedError
from testbed.scenarios import Scenario

#: The default confidence level of every interval.
DEFAULT_LEVEL = 0.95
#: Elite fraction of the cross-entropy method.
CE_ELITE_FRACTION = 0.1
#: Most cross-entropy iterations before giving up on reaching min h = 0.
CE_MAX_ITER = 8


#: ``evaluate(scenario, seeds) -> min h per run [m]`` (NaN or -inf for a failed run).
Evaluate = Callable[[Scenario, Sequence[int]], Array]


@dataclass(frozen=True)
class ViolationEstimate:
    """P(min h < 0) of one design at one knob, with its interval.

    Attributes
    ----------
    probability : float
        The estimate.
    lower, upper : float
        The interval at ``level`` (``upper`` is the stated bound of a safety claim).
    level : float
        Confidence level of the interval.
    runs, violations : int
        Runs simulated and runs with min h < 0 or failed (under the proposal for importance
        sampling).
    method : str
        ``"plain"`` (Clopper-Pearson) or ``"importance"`` (normal interval on the weighted mean).
    shift : tuple of float
        The proposal's mean mu of the standard belief draw ((0, 0) for plain Monte Carlo).
    effective_runs : float
        Effective sample size of the violating runs' weights (``violations`` for plain).
    scale : float
        The proposal's scale c of the standard belief draw (1 for plain Monte Carlo).

    """

    probability: float
    lower: float
    upper: float
    level: float
    runs: int
    violations: int
    method: str
    shift: tuple[float, float] = (0.0, 0.0)
    effective_runs: float = 0.0
    scale: float = 1.0

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return dataclasses.asdict(self)


def clopper_pearson(violations: int, runs: int, level: float = DEFAULT_LEVEL
                    ) -> tuple[float, float]:
    """The exact two-sided binomial interval of ``violations`` in ``runs`` at ``level``."""
    _check_level(level)
    if not 0 <= violations <= runs or runs < 1:
        raise TestbedError(f"need 0 <= violations <= runs and runs >= 1, got {violations} of "
                           f"{runs}")
    alpha = 1.0 - level
    lo = 0.0 if violations == 0 else float(stats.beta.ppf(alpha / 2, violations,
                                                          runs - violations + 1))
    hi = 1.0 if violations == runs else float(stats.beta.ppf(1 - alpha / 2, violations + 1,
                                                             runs - violations))
    return lo, hi


def plain_estimate(violated: Sequence[bool] | np.ndarray,
                   level: float = DEFAULT_LEVEL) -> ViolationEstimate:
    """Plain Monte Carlo: the violation rate and its Clopper-Pearson interval."""
    v = np.asarray(violated, dtype=bool)
    k, n = int(v.sum()), int(v.size)
    lo, hi = clopper_pearson(k, n, level)
    return ViolationEstimate(k / n, lo, hi, level, n, k, "plain", (0.0, 0.0), float(k))


def proposal(scenario: Scenario, shift: Sequence[float] | Array, scale: float = 1.0
             ) -> Scenario:
    """``scenario`` with its belief draw moved to y = c z + mu (mu = ``shift``, c = ``scale``).

    Raises
    ------
    TestbedError
        If the scenario has no belief error to sample (``belief_error_std_m`` = 0), or the
        scale is not a finite number > 0.

    """
    sigma = scenario.obstacle.belief_error_std_m
    if sigma <= 0:
        raise TestbedError(f"scenario {scenario.name!r} has no obstacle belief error "
                           "(belief_error_std_m = 0): nothing to importance-sample")
    mu, c = _shift(shift), _scale(scale)
    ox, oy = scenario.obstacle.belief_offset_m
    obstacle = dataclasses.replace(scenario.obstacle, belief_error_std_m=sigma * c,
                                   belief_offset_m=(float(ox + sigma * mu[0]),
                                                    float(oy + sigma * mu[1])))
    return dataclasses.replace(
        scenario, name=f"{scenario.name}+is({mu[0]:.3g},{mu[1]:.3g},x{c:.3g})", obstacle=obstacle)


def weights(seeds: Sequence[int], shift: Sequence[float] | Array, scale: float = 1.0) -> Array:
    """Target-over-proposal density ratio of each proposal run, c^2 exp((|z|^2 - |y|^2) / 2)."""
    return _weights_at(_draws(seeds), _shift(shift), _scale(scale))


def _weights_at(z: Array, mu: Array, c: float) -> Array:
    """:func:`weights` of the standard draws ``z`` (S, 2) themselves."""
    y = c * z + mu
    return np.asarray(c * c * np.exp(0.5 * (np.sum(z * z, axis=1) - np.sum(y * y, axis=1))),
                      dtype=np.float64)


def importance_estimate(violated: Sequence[bool] | np.ndarray, seeds: Sequence[int],
                        shift: Sequence[float] | Array, scale: float = 1.0,
                        level: float = DEFAULT_LEVEL) -> ViolationEstimate:
    """The importance-sampling estimate from the proposal's runs (same order as ``seeds``).

    With no violation under the proposal the estimate is 0 with no interval of its own
    (``upper`` = nan): the proposal missed the failure region, and only a plain bound applies.
    """
    _check_level(level)
    v = np.asarray(violated, dtype=bool)
    if v.size != len(seeds) or v.size < 2:
        raise TestbedError(f"need one violation flag per seed (at least 2), got {v.size} "
                           f"flags for {len(seeds)} seeds")
    w = weights(seeds, shift, scale)
    x = np.where(v, w, 0.0)
    p = float(x.mean())
    se = float(x.std(ddof=1) / math.sqrt(x.size))
    half = float(stats.norm.ppf(0.5 + level / 2)) * se
    hit = w[v]
    ess = float(hit.sum() ** 2 / np.sum(hit**2)) if hit.size else 0.0
    upper = min(1.0, p + half) if hit.size else math.nan
    mu = _shift(shift)
    return ViolationEstimate(p, max(0.0, p - half), upper, level, int(v.size), int(v.sum()),
                             "importance", (float(mu[0]), float(mu[1])), ess, float(scale))


def cross_entropy_shift(scenario: Scenario, evaluate: Evaluate, seeds: Sequence[int], *,
                        elite: float = CE_ELITE_FRACTION, max_iter: int = CE_MAX_ITER
                        ) -> tuple[tuple[float, float], float, list[dict[str, float]]]:
    """The proposal (mu, c = 1) of the belief draw, by the cross-entropy method.

    Each iteration runs ``seeds`` on :func:`proposal` (mu, 1), takes the elite runs (min h at
    or below the ``elite`` quantile, or below 0 once the quantile is negative) and moves mu to
    their weighted mean draw y. It stops after the first iteration whose quantile reaches 0.
    The scale stays 1 (module docstring: a narrower proposal misses the failure crescent).

    Returns
    -------
    tuple
        mu, c (1) and one record per iteration (``shift_x``, ``shift_y``, ``scale``, ``level_m``:
        the elite quantile of min h [m]).

    Raises
    ------
    TestbedError
        If ``max_iter`` iterations do not bring the elite quantile to 0.

    """
    mu, c = np.zeros(2), 1.0
    trace: list[dict[str, float]] = []
    z = _draws(seeds)
    for _ in range(max_iter):
        min_h = as_min_h(evaluate(proposal(scenario, mu, c), seeds))
        level = max(float(np.quantile(min_h, elite)), 0.0)
        trace.append({"shift_x": float(mu[0]), "shift_y": float(mu[1]), "scale": c,
                      "level_m": level})
        pick = min_h <= level
        w = _weights_at(z, mu, c)[pick]
        y = c * z[pick] + mu
        mu = (w[:, None] * y).sum(axis=0) / w.sum()
        if level <= 0.0:
            return (float(mu[0]), float(mu[1])), c, trace
    raise TestbedError(f"cross-entropy: min h's {elite:g} quantile is still "
                       f"{trace[-1]['level_m'] * 1e3:.2f} mm after {max_iter} iterations")


def estimate(scenario: Scenario, evaluate: Evaluate, seeds: Sequence[int],
             search_seeds: Sequence[int], level: float = DEFAULT_LEVEL) -> ViolationEstimate:
    """The rare-event estimate: a cross-entropy proposal on ``search_seeds``, then ``seeds``."""
    shift, scale, _ = cross_entropy_shift(scenario, evaluate, search_seeds)
    min_h = as_min_h(evaluate(proposal(scenario, shift, scale), seeds))
    return importance_estimate(min_h < 0, seeds, shift, scale, level)


def controller_evaluator(name: str, nthread: int = 1) -> Evaluate:
    """``evaluate`` of a controller (any ``NAME`` or ``NAME@M``): min h of each run, batched."""
    from controllers.registry import make_controller
    from testbed.runner.batched import batch_metrics

    template = make_controller(name)  # resolved once; every batch runs copies of it

    def evaluate(scenario: Scenario, seeds: Sequence[int]) -> Array:
        rows = batch_metrics(scenario, template, list(seeds), nthread=nthread)
        return as_min_h([None if r.get("diverged") else r.get("min_h_m") for r in rows])

    return evaluate


def ideal_evaluator(margin_m: float) -> Evaluate:
    """``evaluate`` of the belief-aware ideal at margin m [m] (closed form, no simulation)."""
    from testbed.study.frontier.ideal import ideal_study

    def evaluate(scenario: Scenario, seeds: Sequence[int]) -> Array:
        return np.asarray(ideal_study(scenario, seeds, [margin_m]).min_h_m[:, 0])

    return evaluate


def as_min_h(values: Sequence[float | None] | Array) -> Array:
    """The min h of each run [m], a failed run (None, NaN) as -inf: a violation."""
    out = np.array([-np.inf if v is None else float(v) for v in values], dtype=float)
    out[np.isnan(out)] = -np.inf
    return out


def _shift(shift: Sequence[float] | Array) -> Array:
    mu = np.asarray(shift, dtype=float)
    if mu.shape != (2,) or not np.all(np.isfinite(mu)):
        raise TestbedError(f"the belief shift is 2 finite numbers (standard deviations), got "
                           f"{shift!r}")
    return mu


def _scale(scale: float) -> float:
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise TestbedError(f"the proposal scale is a finite number > 0, got {scale!r}")
    return float(scale)


def _draws(seeds: Sequence[int]) -> Array:
    return np.array([Scenario.belief_draw(int(s)) for s in seeds], dtype=float).reshape(-1, 2)


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise TestbedError(f"confidence level must be in (0, 1), got {level!r}")

