"""The belief-aware limit: what an ideal tracker that knows only the believed obstacle achieves.

For each seed the ideal tracker follows the reference projected onto {h_believed >= m}
(:func:`testbed.arm.projection.project_outside_disc`) exactly, with no dynamics: its error is
||p_proj - p_ref|| and its safety is judged at the true centre, h_true(p_proj). Per seed and
margin m this gives the RMSE over the run, the RMSE over the obstacle window
(:func:`testbed.runner.metrics.obstacle_window`), min h_true and whether it is violated; over
the seeds, the violation rate, the 0.1 % quantile of min h_true, and the smallest margin of a
grid with no violation. Pure numpy, in closed form (:func:`ideal_tracker`): 1000 seeds x
7001 steps x 61 margins take about 0.7 s on two cores, realizations included. The violation
probability itself, over the belief error's distribution rather than a seed set, is a
quadrature (:func:`ideal_probability`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.projection import TIE_DIRECTION, disc_barrier
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.campaign.spec import CampaignSpec
from testbed.errors import ScenarioError
from testbed.runner.metrics import obstacle_window
from testbed.scenarios import Scenario

#: Default margin grid: 0 to 3 cm in 0.5 mm steps [m].
DEFAULT_MARGINS_M: Array = np.round(np.arange(0.0, 0.03 + 1e-12, 5e-4), 10)
#: Reference sampling period of the study [s]: the control period.
DT_S: float = CONTROL_PERIOD_S


@dataclass(frozen=True)
class IdealStudy:
    """The ideal tracker over seeds x margins (all arrays (S, M) unless stated).

    Attributes
    ----------
    seeds : array (S,) of int
    margins_m : array (M,)
        Margins m [m].
    rmse_m : RMSE of the ideal tracker over the run [m].
    window_rmse_m : RMSE over the obstacle window [m] (NaN where a seed has no window).
    min_h_m : min over the run of h_true(p_proj) [m].
    violated : bool, min_h_m < 0.

    """

    seeds: np.ndarray
    margins_m: Array
    rmse_m: Array
    window_rmse_m: Array
    min_h_m: Array
    violated: np.ndarray

    @property
    def violation_rate(self) -> Array:
        """Fraction of seeds with min h_true < 0, per margin (M,)."""
        return np.asarray(np.mean(self.violated, axis=0), dtype=np.float64)

    def min_h_quantile(self, q: float = 0.001) -> Array:
        """The q-quantile over seeds of min h_true, per margin (M,) [m] (linear interpolation)."""
        return np.asarray(np.quantile(self.min_h_m, q, axis=0), dtype=np.float64)

    def smallest_safe_margin(self) -> float | None:
        """Smallest margin of the grid with no violation over the seeds [m]; None if none."""
        safe = np.flatnonzero(~np.any(self.violated, axis=0))
        return float(self.margins_m[safe[0]]) if safe.size else None

    def table(self) -> list[dict[str, float]]:
        """One row per margin: margin, mean RMSE, mean window RMSE, violation rate, q0.1 % min h."""
        q = self.min_h_quantile()
        return [{"margin_m": float(m), "rmse_m": float(np.mean(self.rmse_m[:, i])),
                 "window_rmse_m": float(np.nanmean(self.window_rmse_m[:, i])),
                 "violation_rate": float(self.violation_rate[i]), "min_h_q001_m": float(q[i])}
                for i, m in enumerate(self.margins_m)]


def campaign_seeds(scenario: Scenario, runs: int = 1000, seed: int = 0) -> list[int]:
    """The realization seeds of a campaign's runs 0..runs-1 (``CampaignSpec.seeds``)."""
    return CampaignSpec(scenario, ("ideal",), runs, seed).seeds()


def ideal_tracker(p_ref: Array, t: Array, believed: Array, true: Array, ring_radius: float,
                  margins_m: Sequence[float] | Array) -> dict[str, Array]:
    """The ideal tracker's measures for S believed/true centres and M margins.

    Closed form of :func:`testbed.arm.projection.project_outside_disc` (equal to rounding,
    tested): a point at distance d < r = ring_radius + m from c_b moves radially onto the
    circle of radius r, so its error is r - d, and it lands at c_b + r u (u the unit vector
    from c_b, :data:`TIE_DIRECTION` at c_b), at distance sqrt(|e|^2 + 2 r e.u + r^2) from the
    true centre, e = c_b - c_true, which is increasing in e.u. With each seed's steps sorted by
    d, the moved points of margin m are a prefix: their squared errors are prefix sums of
    1, d and d^2, their min h_true a prefix min of e.u, and the unmoved points' min h_true a
    suffix min, so every margin costs O(S) after one O(S K log K) sort.

    Parameters
    ----------
    p_ref : array (N, 2)
        Reference positions [m].
    t : array (N,)
        Their times [s] (for the obstacle window).
    believed, true : arrays (S, 2)
        Believed and true obstacle centres of each seed [m].
    ring_radius : float
        R_o + d_s [m].
    margins_m : sequence of float
        Margins m >= 0 [m].

    Returns
    -------
    dict of arrays (S, M)
        ``rmse_m``, ``window_rmse_m`` (NaN without a window), ``min_h_m`` [m].

    """
    margins = np.asarray(margins_m, dtype=float)
    if margins.size == 0 or np.any(margins < 0):
        raise ScenarioError(f"margins must be a non-empty list of values >= 0, got {margins_m!r}")
    g = _near_steps(np.asarray(p_ref, dtype=float), np.asarray(t, dtype=float),
                    np.asarray(believed, dtype=float), np.asarray(true, dtype=float),
                    ring_radius, ring_radius + float(margins.max()))
    d, pre = _sorted_prefixes(g)
    eu_min, h_rest = pre["eu_min"], pre["h_rest"]
    rows = np.arange(len(d))
    out = {k: np.empty((len(d), margins.size)) for k in ("rmse_m", "window_rmse_m", "min_h_m")}
    for i, m in enumerate(margins):
        r = ring_radius + m
        k = np.sum(d < r, axis=1)  # each seed's moved steps: a prefix of the sorted ones
        at = (rows, k)
        sq = k * r * r - 2 * r * pre["d1"][at] + pre["d2"][at]
        sq_w = pre["w0"][at] * r * r - 2 * r * pre["w1"][at] + pre["w2"][at]
        out["rmse_m"][:, i] = np.sqrt(np.maximum(sq, 0.0) / g["n"])
        with np.errstate(invalid="ignore", divide="ignore"):
            out["window_rmse_m"][:, i] = np.sqrt(np.maximum(sq_w, 0.0) / g["w_count"])
        moved = np.sqrt(np.maximum(g["ee"] + 2 * r * eu_min[at] + r * r, 0.0)) - ring_radius
        out["min_h_m"][:, i] = np.minimum.reduce([moved, h_rest[at], g["h_far"]])
    return out


def _sorted_prefixes(g: dict[str, Any]) -> tuple[Array, dict[str, Array]]:
    """Each seed's near steps sorted by d, and the prefix sums / mins of :func:`ideal_tracker`.

    Entry j of a prefix array covers the first j sorted steps (j = 0..K): sums of d, d^2 and
    the window-weighted 1, d, d^2 (``d1 d2 w0 w1 w2``), the min of e.u (``eu_min``, inf at 0);
    ``h_rest[j]`` is the min of h_true(p_ref) over steps j..K-1 (inf at K).
    """
    order = np.argsort(g["dist"], axis=1)
    d, w, eu, h = (np.take_along_axis(g[k], order, axis=1) for k in ("dist", "window", "eu", "h"))
    zero = np.zeros((len(d), 1))
    pre = {k: np.concatenate([zero, np.cumsum(v, axis=1)], axis=1)
           for k, v in (("d1", d), ("d2", d * d), ("w0", w), ("w1", w * d), ("w2", w * d * d))}
    pre["eu_min"] = np.concatenate([zero + np.inf, np.minimum.accumulate(eu, axis=1)], axis=1)
    pre["h_rest"] = np.concatenate(
        [np.minimum.accumulate(h[:, ::-1], axis=1)[:, ::-1], zero + np.inf], axis=1)
    return d, pre


def _near_steps(p_ref: Array, t: Array, believed: Array, true: Array, ring_radius: float,
                reach: float) -> dict[str, Any]:
    """Per-seed quantities on the K steps some believed disc of radius ``reach`` may contain.

    Returns ``dist`` ||p - c_b||, ``eu`` e.u, ``h`` h_true(p_ref), ``window`` (all (S, K)),
    ``ee`` |e|^2 (S,), ``h_far`` min h_true(p_ref) over the other steps (S,), ``w_count`` the
    window's length (S,) and ``n`` = N. Steps are kept by a bound from the mean believed
    centre, so (S, N) arrays are never formed.
    """
    mean = believed.mean(axis=0)
    spread = float(np.max(np.hypot(*(believed - mean).T)))
    keep = disc_barrier(p_ref, mean, reach + spread) < 1e-9  # 1e-9 m: rounding slack
    centres, inverse = np.unique(true, axis=0, return_inverse=True)
    inverse = np.ravel(inverse)
    windows = np.zeros((len(centres), len(p_ref)), dtype=bool)
    h_far = np.full(len(centres), np.inf)
    for j, centre in enumerate(centres):
        mask = obstacle_window(t, p_ref, centre, ring_radius)
        windows[j] = False if mask is None else mask
        if not keep.all():
            h_far[j] = disc_barrier(p_ref[~keep], centre, ring_radius).min()
    near = p_ref[keep][None]
    vec = near - believed[:, None]
    dist = np.hypot(vec[..., 0], vec[..., 1])
    e = believed - true
    at_c = dist == 0.0
    eu = np.where(at_c, (e @ np.asarray(TIE_DIRECTION))[:, None],
                  np.einsum("si,ski->sk", e, vec) / np.where(at_c, 1.0, dist))
    return {"dist": dist, "eu": eu, "h": disc_barrier(near, true[:, None], ring_radius),
            "window": windows[inverse][:, keep].astype(float), "ee": np.sum(e**2, axis=1),
            "h_far": h_far[inverse], "w_count": windows.sum(axis=1)[inverse], "n": len(p_ref)}


def ideal_study(scenario: Scenario, seeds: Sequence[int],
                margins_m: Sequence[float] = tuple(DEFAULT_MARGINS_M)) -> IdealStudy:
    """The ideal tracker of ``scenario`` for each seed's believed and true obstacle.

    Parameters
    ----------
    scenario : Scenario
        The experiment: reference ``path`` and ``duration_s``, obstacle radius and d_s.
    seeds : sequence of int
        Realization seeds (:func:`campaign_seeds` for a campaign's).
    margins_m : sequence of float
        Margin grid m >= 0 [m], increasing for :meth:`IdealStudy.smallest_safe_margin`.

    """
    traj = sample_trajectory(scenario.path, DT_S, scenario.duration_s)
    real = [scenario.realize(int(s)) for s in seeds]
    believed = np.array([r.obstacle_belief for r in real])
    true = np.array([r.obstacle_true for r in real])
    ring = scenario.obstacle.radius + scenario.obstacle.safety_distance
    res = ideal_tracker(traj.p, traj.t, believed, true, ring, margins_m)
    return IdealStudy(seeds=np.asarray(seeds, dtype=np.int64),
                      margins_m=np.asarray(margins_m, dtype=float), rmse_m=res["rmse_m"],
                      window_rmse_m=res["window_rmse_m"], min_h_m=res["min_h_m"],
                      violated=res["min_h_m"] < 0)


def ideal_probability(scenario: Scenario, margins_m: Sequence[float] | Array, *,
                      directions: int = 360, radii: int = 161, reach: float = 8.0,
                      chunk: int = 4000) -> Array:
    """P(violation) of the belief-aware ideal at each margin, by quadrature over the belief draw.

    The ideal's min h is a function of the standard draw y alone (no dynamics, no noise).
    In polar form y = r (cos theta, sin theta), P = (1 / 2 pi) int dtheta
    int r exp(-r^2 / 2) 1[min h(r, theta) < 0] dr: each ray's violated intervals, their ends
    interpolated linearly between the ``radii`` grid points on [0, ``reach``], integrate to
    exp(-a^2 / 2) - exp(-b^2 / 2); the rays are averaged (trapezoid rule on a periodic
    integrand). Beyond ``reach`` (8 sigma: a tail of 1e-14) a violated ray counts in full.

    Returns
    -------
    array (M,)
        The probability per margin.

    """
    sigma = scenario.obstacle.belief_error_std_m
    if sigma <= 0:
        raise ScenarioError(f"scenario {scenario.name!r} has no obstacle belief error")
    theta = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    r = np.linspace(0.0, reach, radii)
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    y = (unit[:, None, :] * r[None, :, None]).reshape(-1, 2)
    true = np.asarray(scenario.obstacle_centre, dtype=float)
    believed = true + np.asarray(scenario.obstacle.belief_offset_m) + sigma * y
    traj = sample_trajectory(scenario.path, DT_S, scenario.duration_s)
    ring = scenario.obstacle.radius + scenario.obstacle.safety_distance
    h = np.concatenate([
        ideal_tracker(traj.p, traj.t, believed[i:i + chunk],
                      np.broadcast_to(true, (len(believed[i:i + chunk]), 2)), ring,
                      margins_m)["min_h_m"]
        for i in range(0, len(believed), chunk)]).reshape(directions, radii, -1)
    return np.array([_ray_mass(r, h[:, :, j]).mean() for j in range(h.shape[2])])


def _ray_mass(r: Array, h: Array) -> Array:
    """Per ray (rows of ``h``, min h on the grid ``r``): the Rayleigh mass where h < 0."""
    mass = np.zeros(len(h))
    for i, row in enumerate(h):
        bad = row < 0
        if not bad.any():
            continue
        edges = np.flatnonzero(np.diff(bad.astype(int)))
        cuts = [r[k] + (r[k + 1] - r[k]) * row[k] / (row[k] - row[k + 1]) for k in edges]
        points = ([0.0] if bad[0] else []) + cuts + ([math.inf] if bad[-1] else [])
        for a, b in zip(points[::2], points[1::2], strict=True):
            mass[i] += math.exp(-0.5 * a * a) - (0.0 if b == math.inf else math.exp(-0.5 * b * b))
    return mass


def ideal_margin_at_level(scenario: Scenario, level: float, *, resolution_m: float = 2.5e-4,
                          upper_m: float = 0.05, directions: int = 180, radii: int = 81
                          ) -> float:
    """The smallest margin [m] on a grid of ``resolution_m`` whose ideal P(violation) <= ``level``.

    One :func:`ideal_probability` call over the whole margin grid (its cost is in the belief
    draws, not in the margins), then the first grid margin at or below ``level``.

    Raises
    ------
    ScenarioError
        If ``level`` is not in (0, 1), or even ``upper_m`` violates more often than ``level``.

    """
    if not 0.0 < level < 1.0:
        raise ScenarioError(f"a violation level in (0, 1), got {level!r}")
    grid = np.round(np.arange(0.0, upper_m + 0.5 * resolution_m, resolution_m), 10)
    p = ideal_probability(scenario, grid, directions=directions, radii=radii)
    ok = np.flatnonzero(p <= level)
    if not ok.size:
        raise ScenarioError(f"the ideal violates more often than {level:g} even at margin "
                            f"{upper_m * 1e3:g} mm")
    return float(grid[ok[0]])
