"""Degradation as Table IV defines it, per controller, at each point of a sweep (issue 12).

A *point* is a scenario: a regime's obstacle-free twin (``--regimes paper,paper_soft``), or a
base scenario with one ``--set`` key at each of several values (``--axis
actuation.kv_scale=1,0.3,0.1``). At each point every controller is its regime's own design
where one is stored (:func:`testbed.runner.regime.in_regime`), else the default regime's, run
anyway and marked ``foreign`` (the sweep's purpose is to see what happens off-design).

Degradation of one plant i: d_i = 100 (RMSE_i - RMSE_0) / RMSE_0 [%], RMSE_0 the same controller
on the nominal plant (masses and inertias 1), all with the point's disturbance, noise (seed
``seed``) and the obstacle out of reach. The plants: the 8 corners of +-spread (mass and inertia
of each link scaled by the same factor, as the cover's corners) and ``interior`` random samples
(masses and inertias drawn independently, seeds ``seed + 1 ...``). Reported: the worst corner
(largest d_i over the corners, and which) and the mean over corners and samples.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.regime_store import design_regime
from controllers.registry import make_controller
from testbed.errors import TestbedError
from testbed.runner import run_batch, simulate
from testbed.runner.regime import in_regime, regime_mismatch
from testbed.scenarios import SCENARIOS, Scenario, Uncertainty
from testbed.scenarios.overrides import apply_overrides
from testbed.scenarios.regime import DEFAULT_REGIME, regime_name

#: The controllers of Table IV (``mpc_torque``: the MPC of the torque level).
SWEEP_CONTROLLERS: tuple[str, ...] = ("ctc", "mpc", "mpc_torque", "hinf", "mu", "mu_cbf",
                                      "dsa_mu", "dsa_mu_task")


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its label (regime name or ``KEY=VALUE``) and its scenario."""

    label: str
    scenario: Scenario


def free_twin(regime: str) -> Scenario:
    """The obstacle-free scenario of a registered regime (``paper_free`` for ``paper``)."""
    return SCENARIOS.get(f"{regime}_free")


def regime_points(regimes: Sequence[str]) -> list[SweepPoint]:
    """One point per registered regime: its obstacle-free twin."""
    return [SweepPoint(r, free_twin(r)) for r in regimes]


def axis_points(base: Scenario, key: str, values: Sequence[Any]) -> list[SweepPoint]:
    """One point per value of ``key`` (any ``--set`` key) on ``base``."""
    return [SweepPoint(f"{key}={v}", dataclasses.replace(
        apply_overrides(base, {key: v}), name=f"{base.name}[{key}={v}]")) for v in values]


def corners(spread: float) -> list[tuple[float, float, float]]:
    """The 8 mass/inertia corners of +-``spread`` (links 1..3)."""
    return [(a, b, c) for a, b, c in itertools.product((1 - spread, 1 + spread), repeat=3)]


def _with(scenario: Scenario, uncertainty: Uncertainty) -> Scenario:
    return dataclasses.replace(scenario, uncertainty=uncertainty)


def _rmse(rows: Sequence[dict[str, Any]]) -> list[float]:
    return [float("nan") if r["diverged"] else float(r["rmse_m"]) for r in rows]


def degradation(scenario: Scenario, name: str, *, interior: int = 8, seed: int = 0,
                spread: float | None = None) -> dict[str, Any]:
    """Nominal RMSE and the degradation of controller ``name`` at one point (module docstring).

    Returns a row: ``controller``, ``resolved`` (the stored design used), ``design_regime``,
    ``foreign``, ``rmse_nominal_m``, ``rmse_corners_m`` (8), ``rmse_interior_m``,
    ``worst_corner_pct`` and ``worst_corner`` (its factors), ``mean_pct``, ``diverged``.
    """
    spread = scenario.uncertainty.spread if spread is None else spread
    resolved = in_regime(name, scenario)
    template = make_controller(resolved)
    if scenario.actuation.level == "torque" and template.command_level != "torque":
        raise TestbedError(f"{name!r} commands {template.command_level!r}: it cannot run at the "
                           f"torque level of {scenario.name!r}")
    regime = design_regime(template)
    if regime not in (None, DEFAULT_REGIME, regime_name(scenario)):
        raise TestbedError(f"{name!r} was designed for regime {regime!r}: only the default "
                           f"regime's designs stand in where a regime stores none "
                           f"({regime_name(scenario)!r})")
    nominal = simulate(_with(scenario, Uncertainty(mode="none")), make_controller(resolved),
                       seed).metrics
    corner_rows = [simulate(_with(scenario, Uncertainty(mode="fixed", mass_scale=c,
                                                        inertia_scale=c)),
                            make_controller(resolved), seed).metrics for c in corners(spread)]
    sampled = _with(scenario, Uncertainty(mode="sampled", spread=spread))
    inner = run_batch(sampled, template, [seed + 1 + i for i in range(interior)],
                      keep_logs=False, nthread=1) if interior else []
    rm0 = float("nan") if nominal["diverged"] else float(nominal["rmse_m"])
    rc, ri = _rmse(corner_rows), _rmse([r.metrics for r in inner])
    dc = [100.0 * (v - rm0) / rm0 for v in rc]
    da = dc + [100.0 * (v - rm0) / rm0 for v in ri]
    worst = int(np.nanargmax(dc)) if not np.all(np.isnan(dc)) else 0
    return {
        "point_regime": regime_name(scenario), "controller": name, "resolved": resolved,
        "design_regime": design_regime(template) or "-",
        "foreign": regime_mismatch(scenario, resolved, template) is not None,
        "rmse_nominal_m": rm0, "rmse_corners_m": rc, "rmse_interior_m": ri,
        "worst_corner_pct": float(dc[worst]), "worst_corner": list(corners(spread)[worst]),
        "mean_pct": float(np.mean(da)) if not np.any(np.isnan(da)) else float("nan"),
        "diverged": int(sum(np.isnan(rc)) + sum(np.isnan(ri)) + np.isnan(rm0)),
    }


#: What "(foreign)" marks on a progress line, said once before the first.
FOREIGN_NOTE = ("(foreign): a design of another regime run at this point, because the point's "
                "regime stores none of its own (docs/regimes.md)")


def _progress(label: str, name: str, row: dict[str, Any], explained: bool) -> None:
    """One progress line of the sweep; :data:`FOREIGN_NOTE` before the first foreign row."""
    if row["foreign"] and not explained:
        print(FOREIGN_NOTE, flush=True)
    print(f"{label:>24s} {name:12s} nominal {1e3 * row['rmse_nominal_m']:.3f} mm, worst corner "
          f"{row['worst_corner_pct']:+.1f} %, mean {row['mean_pct']:+.1f} %"
          + (" (foreign)" if row["foreign"] else ""), flush=True)


def run_sweep(points: Sequence[SweepPoint], controllers: Sequence[str] = SWEEP_CONTROLLERS,
              *, interior: int = 8, seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Every controller at every point; ``rows`` (one per point and controller) and ``skipped``.

    A controller that cannot run at a point (a velocity design at the torque level, a name the
    point's regime cannot build) is listed in ``skipped`` with the reason, not run.
    """
    rows, skipped = [], []
    explained = False  # "(foreign)" is explained at its first line
    for point in points:
        for name in controllers:
            try:
                row = degradation(point.scenario, name, interior=interior, seed=seed)
            except TestbedError as exc:
                skipped.append({"point": point.label, "controller": name, "reason": str(exc)})
                continue
            rows.append({"point": point.label, **row})
            if progress:
                _progress(point.label, name, row, explained)
                explained = explained or row["foreign"]
    return {"points": [{"label": p.label, "scenario": p.scenario.to_dict(),
                        "regime": regime_name(p.scenario)} for p in points],
            "controllers": list(controllers), "interior": interior, "seed": seed,
            "default_regime": DEFAULT_REGIME, "rows": rows, "skipped": skipped}
