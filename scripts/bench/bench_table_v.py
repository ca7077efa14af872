"""Benchmark: the Table V campaign (every paper controller x N runs on ``paper``) in lockstep.

For each controller the N runs go through ``testbed.runner.batch_metrics`` (one MuJoCo batch,
the controller's vectorized form or N looped copies), and the bare ``Batch.step()`` of the same
N plants for the same number of control steps is timed in the same process, interleaved, so
the ratio wall / bare says what the controllers and the loop cost on top of the physics.

Each repeat runs the baseline (``--baseline``, default ``dsa_mu``), every controller, and the
baseline again, so each controller's cost per run is also given relative to the baseline's in
the same repeat (``x base``: the median over the repeats of wall / the mean of the repeat's two
baseline walls, all campaigns of N runs), which cancels most of a shared machine's load.
Medians over ``--repeats``.

Usage: ``python scripts/bench/bench_table_v.py [--runs 200] [--duration 7] [--repeats 1]
[--controllers mpc,mpc_task] [--baseline dsa_mu] [--json]``; results in
``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from typing import Any

import numpy as np

from controllers.registry import make_controller
from testbed.arm.model import actuator_ids, substeps
from testbed.runner.batched import batch_metrics
from testbed.runner.plant import batch_plant
from testbed.scenarios import SCENARIOS, Scenario
from testbed.study.compare.study import PAPER_CONTROLLERS
from testbed.study.frontier.ideal import campaign_seeds


def bare_batch(scenario: Scenario, seeds: list[int], level: str) -> float:
    """Wall time [s] of ``Batch.step()`` for the runs' plants over the scenario's steps."""
    realizations = [scenario.realize(s) for s in seeds]
    base, batch = batch_plant(scenario, realizations, level)  # type: ignore[arg-type]
    acts = actuator_ids(base, level)  # type: ignore[arg-type]
    batch.bind("ctrl")[:, acts[0] : acts[0] + 3] = 0.1
    n_steps = int(round(scenario.duration_s / 1e-3)) * substeps(base)
    start = time.perf_counter()
    batch.step(nstep=n_steps)
    return time.perf_counter() - start


def campaign(scenario: Scenario, name: str, seeds: list[int]) -> dict[str, Any]:
    """One campaign of ``name``: wall and CPU time [s], the bare physics beside it, failures."""
    controller = make_controller(name)
    start, cpu = time.perf_counter(), time.process_time()
    metrics = batch_metrics(scenario, controller, seeds)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    failed = sum(1 for m in metrics if m.get("failure") is not None)
    return {"wall_s": wall, "cpu_s": cpu, "failed": failed,
            "bare_s": bare_batch(scenario, seeds, controller.command_level)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--duration", type=float, default=7.0)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--controllers", default=",".join(PAPER_CONTROLLERS),
                        help="comma-separated names (default: the paper's)")
    parser.add_argument("--baseline", default="dsa_mu",
                        help="the controller every cost is also given relative to")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    scenario = dataclasses.replace(SCENARIOS.get("paper"), duration_s=args.duration,
                                   settle_window_s=(0.0, args.duration))
    seeds = campaign_seeds(scenario, args.runs)
    names = [n for n in args.controllers.split(",") if n != args.baseline]
    names = [args.baseline, *names]
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    base = []
    for _ in range(args.repeats):  # interleaved: every repeat sees the same machine load
        for name in names:
            runs[name].append(campaign(scenario, name, seeds))
        after = campaign(scenario, args.baseline, seeds)["wall_s"]  # the baseline again
        base.append(0.5 * (runs[args.baseline][-1]["wall_s"] + after))
    rows = []
    for name in names:
        walls = [r["wall_s"] for r in runs[name]]
        rows.append({
            "controller": name, "wall_s": statistics.median(walls),
            "cpu_s": statistics.median(r["cpu_s"] for r in runs[name]),
            "bare_s": statistics.median(r["bare_s"] for r in runs[name]),
            "ms_per_run": 1e3 * statistics.median(walls) / args.runs,
            "x_base": statistics.median(w / b for w, b in zip(walls, base, strict=True)),
            "x_base_all": [round(w / b, 3) for w, b in zip(walls, base, strict=True)],
            "failed": runs[name][-1]["failed"]})
    total, bare = sum(r["wall_s"] for r in rows), sum(r["bare_s"] for r in rows)
    out = {"runs": args.runs, "duration_s": args.duration, "repeats": args.repeats,
           "baseline": args.baseline, "rows": rows, "total_s": total, "bare_s": bare,
           "ratio": total / bare}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"Table V campaign: {args.runs} runs x {args.duration} s per controller on paper, "
          f"medians of {args.repeats}")
    for r in rows:
        print(f"{r['controller']:16s} {r['wall_s']:8.1f} s  {r['ms_per_run']:7.1f} ms/run  "
              f"bare {r['bare_s']:6.1f} s  x{r['wall_s'] / r['bare_s']:6.2f}  "
              f"x{r['x_base']:5.2f} {args.baseline}  failed {r['failed']}")
    print(f"{'all':16s} {total:8.1f} s  bare {bare:6.1f} s  x{total / bare:6.2f}")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
