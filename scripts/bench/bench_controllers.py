"""Per-step controller time on `paper`, every controller, beside the paper's 0.68 ms.

Usage::

    python scripts/bench_controllers.py [--scenario paper] [--seed 0] [--json OUT.json]

Each controller gets one short warm-up run (imports, caches, first solver calls; not counted)
and then one full measured run; the runner times every ``controller.step`` call with
``time.perf_counter``. The time is the controller's alone (physics excluded). Reports median,
p95 and max per step [us], plus the fallback/filter counters of ``mpc`` and the CBF filters.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from controllers.base import Controller  # noqa: E402
from controllers.mpc.controller import MPC  # noqa: E402
from controllers.registry import controller_names, make_controller  # noqa: E402
from controllers.safety.cbf.filter import CBFFilter  # noqa: E402
from testbed.errors import TestbedError  # noqa: E402
from testbed.runner import simulate  # noqa: E402
from testbed.scenarios import resolve_scenario  # noqa: E402

#: The paper's CPU time per control step (Table V) [ms].
PAPER_CPU_MS = 0.68
#: Targets of issue 5 [us]: (median or p95 bound, max bound) per family.
TARGETS = {"lti": "< 5 us", "cbf": "filter < 15 us", "mpc": "median < 200 us, max < 1000 us"}


def factories() -> dict[str, Callable[[], Controller]]:
    """Every registry controller (built-ins, cascades, MPC and the synthesized designs)."""
    return {name: functools.partial(make_controller, name) for name in controller_names()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    scenario = resolve_scenario(args.scenario)
    warmup = dataclasses.replace(scenario, duration_s=0.3, settle_window_s=(0.0, 0.3))
    rows, skipped = [], []
    for name, make in factories().items():
        try:
            simulate(warmup, make(), seed=args.seed)
            controller = make()
        except TestbedError as exc:  # e.g. a half-written synthesized file
            skipped.append(f"{name}: {exc}")
            continue
        result = simulate(scenario, controller, seed=args.seed)
        us = result.log.cpu_s * 1e6
        row = {
            "controller": name, "level": result.command_level,
            "median_us": float(np.median(us)), "p95_us": float(np.percentile(us, 95)),
            "max_us": float(np.max(us)), "steps": int(len(us)),
            "rmse_m": result.metrics["rmse_m"], "min_h_m": result.metrics["min_h_m"],
            "diverged": result.diverged,
        }
        if isinstance(controller, MPC):
            row["stats"] = dict(controller.stats)
        elif isinstance(controller, CBFFilter):
            row["stats"] = controller.stats.as_dict()
        rows.append(row)

    print(f"# per-step controller time on `{scenario.name}`, seed {args.seed}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"paper (Table V): {PAPER_CPU_MS * 1e3:.0f} us per step; targets: {TARGETS}\n")
    print("| controller | level | median [us] | p95 [us] | max [us] | vs paper (median) "
          "| RMSE [m] | min h [m] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['controller']} | {r['level']} | {r['median_us']:.1f} | {r['p95_us']:.1f} "
              f"| {r['max_us']:.1f} | {r['median_us'] / (PAPER_CPU_MS * 1e3):.3f}x "
              f"| {r['rmse_m']:.5f} | {r['min_h_m']:.4f} |")
    for line in skipped:
        print(f"\nskipped {line}")
    for r in rows:
        if "stats" in r:
            print(f"\n{r['controller']} stats: {json.dumps(r['stats'])}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
