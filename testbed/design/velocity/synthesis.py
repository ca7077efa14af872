"""Synthesis per regime: identification, cover and the designs for one regime's plant.

``python -m testbed synthesize --regime paper_soft`` (or ``--scenario S``) runs the pipeline of
:mod:`testbed.design.velocity.designs` on the regime's plant: the N4SID data come from ``nominal``
with the regime's actuation and lap
(:func:`testbed.design.identify.identification_scenario`), the cover from MuJoCo
linearizations of the regime's scenario at the mass/inertia corners, the barrier from its obstacle;
the weights are the default regime's (:class:`DesignConfig`). The default regime (``paper``) is
:func:`testbed.design.velocity.designs.synthesize_all` itself, stored in
``controllers/synthesized/``; every other regime goes to ``controllers/synthesized/<regime>/`` with
a ``regime.json`` that records the scenario, each design's mu / gamma / order or why it failed, and
the wall time of each stage. docs/regimes.md.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from controllers.mpc.store import PREDICTION_MODEL_FILE, save_prediction_model
from controllers.regime_store import regime_dir
from controllers.robust.structure.ucover import ucover
from testbed.design.regimes import (
    LOW_GRID,
    cover_summary,
    hold_below,
    run_design,
    say,
    write_manifest,
)
from testbed.design.stored import DesignContext, save_design
from testbed.design.uncertainty import COVER_GRID, COVER_ORDER, plant_family
from testbed.design.velocity.designs import (
    DESIGNS,
    DesignConfig,
    prepare,
    synthesize,
    synthesize_all,
)
from testbed.scenarios import Scenario
from testbed.scenarios.regime import DEFAULT_REGIME, regime_name

#: The designs synthesized for a velocity-level regime other than the default (the ablation
#: ``dsa_mu_literal`` is the default regime's only).
REGIME_DESIGNS: tuple[str, ...] = ("hinf", "mu", "dsa_mu", "dsa_mu_task")


def synthesize_regime(scenario: Scenario, names: Sequence[str] | None = None,
                      directory: str | Path | None = None, cfg: DesignConfig | None = None,
                      verbose: bool = True) -> dict[str, float]:
    """Synthesize and store the designs of ``scenario``'s regime; wall time per stage [s].

    A design whose synthesis fails (mu step, an unstable controller the executor refuses, a
    certificate check) is recorded in ``regime.json`` with its error and the others go on.
    """
    from controllers.registry import SYNTHESIZED_DIR

    regime = regime_name(scenario)
    if regime == DEFAULT_REGIME:
        return synthesize_all(tuple(names or DESIGNS), directory, cfg, verbose)
    if scenario.actuation.level == "torque":
        from testbed.design.torque.synthesis import synthesize_torque

        return synthesize_torque(scenario, names, directory, verbose)
    out = Path(directory) if directory is not None else regime_dir(SYNTHESIZED_DIR, regime)
    names = tuple(names or REGIME_DESIGNS)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    say(verbose, f"regime {regime}: identifying on {scenario.name}'s plant, covering ...")
    ctx = prepare_regime(scenario)
    save_prediction_model(ctx.plant_discrete, out / PREDICTION_MODEL_FILE)
    timings["prepare"] = time.perf_counter() - start
    results: dict[str, dict[str, Any]] = {}
    for name in names:
        t0 = time.perf_counter()
        results[name] = run_design(functools.partial(
            _synthesize_and_save, name, ctx, cfg, out, verbose), name, verbose)
        timings[name] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    write_manifest(out, regime, scenario, results, timings, cover=cover_summary(ctx))
    return timings


def prepare_regime(scenario: Scenario) -> DesignContext:
    """:func:`~testbed.design.velocity.designs.prepare`, cover refitted with :func:`hold_below`."""
    ctx = prepare(scenario)
    family = plant_family(ctx.plant_discrete, scenario, COVER_GRID,
                          spread=scenario.uncertainty.spread)
    omega, nominal, responses = hold_below(family, ctx.plant_discrete, LOW_GRID)
    cover = ucover(nominal, responses, omega, order=COVER_ORDER, side="input")
    return dataclasses.replace(ctx, cover=cover)


def _synthesize_and_save(name: str, ctx: DesignContext, cfg: DesignConfig | None, out: Path,
                         verbose: bool) -> list[Path]:
    return save_design(synthesize(name, ctx, cfg, verbose), out)
