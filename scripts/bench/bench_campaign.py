"""Benchmark: system-control-steps/s of single, pool, lockstep and bare ``Batch.step()``.

Also the wall time of a 1000-run campaign.

A system-control-step is one 1 ms control period of one simulation (the controller call plus
the physics substeps). Every loop runs the `paper` scenario (mass/inertia samples, noise,
disturbance) with an order-30 LTI controller, except the bare batch, which steps the plants
with a constant command and no controller (the reference's full-speed joint velocity, so the
arm moves as in the closed loop). Repeats are interleaved and medians reported;
ratios are against the bare batch at the same N, measured in the same run.

Usage: ``python scripts/bench_campaign.py [--repeats 3] [--duration 2] [--threads 2]
[--campaign-runs 1000 --campaign-duration 10] [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sim import order30_lti  # noqa: E402

from controllers.lti.executor import LTIController  # noqa: E402
from testbed.arm.model import substeps  # noqa: E402
from testbed.arm.reference import sample_trajectory  # noqa: E402
from testbed.campaign.run import (  # noqa: E402
    CampaignSpec,
    LocalExecutor,
    available_cpus,
    run_campaign,
)
from testbed.runner import simulate  # noqa: E402
from testbed.runner.batched import batch_metrics  # noqa: E402
from testbed.runner.plant import make_plant  # noqa: E402
from testbed.scenarios import SCENARIOS, Scenario  # noqa: E402


def scenario_of(duration: float) -> Scenario:
    base = SCENARIOS.get("paper")
    lo, hi = base.settle_window_s
    window = (lo, hi) if hi <= duration else (0.0, duration)
    return dataclasses.replace(base, duration_s=duration, settle_window_s=window)


def bare(scenario: Scenario, n: int, threads: int) -> float:
    """System-steps/s of ``Batch.step()`` alone: n plants, constant command, no controller."""
    model = make_plant(scenario, scenario.realize(0), "velocity")
    batch = mujoco.batch.Batch(model, n, nthread=threads)
    qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
    batch.reset()
    traj = sample_trajectory(scenario.path, 1e-3, 2.0)
    qpos[:] = traj.q[0]
    ctrl[:, :3] = traj.qdot[-1]
    batch.forward()
    steps, n_sub = int(round(scenario.duration_s / 1e-3)), substeps(model)
    start = time.perf_counter()
    for _ in range(steps):
        batch.step(nstep=n_sub)
    return n * steps / (time.perf_counter() - start)


def lockstep(scenario: Scenario, n: int, threads: int) -> float:
    """System-steps/s of batched lockstep with the batched LTI (setup and metrics included)."""
    steps = int(round(scenario.duration_s / 1e-3))
    start = time.perf_counter()
    batch_metrics(scenario, LTIController(order30_lti()), list(range(n)), nthread=threads)
    return n * steps / (time.perf_counter() - start)


def _one(args: tuple[Scenario, int]) -> None:
    simulate(args[0], LTIController(order30_lti()), args[1])


def single(scenario: Scenario, runs: int) -> float:
    """System-steps/s of ``simulate`` run after run in this process."""
    steps = int(round(scenario.duration_s / 1e-3))
    start = time.perf_counter()
    for seed in range(runs):
        _one((scenario, seed))
    return runs * steps / (time.perf_counter() - start)


def pool(scenario: Scenario, runs: int, workers: int, executor: ProcessPoolExecutor) -> float:
    """System-steps/s of ``simulate`` on a warm process pool of ``workers`` processes."""
    steps = int(round(scenario.duration_s / 1e-3))
    start = time.perf_counter()
    list(executor.map(_one, [(scenario, s) for s in range(runs)]))
    return runs * steps / (time.perf_counter() - start)


def campaign(runs: int, duration: float, threads: int, chunk: int) -> float:
    """Wall time [s] of a fresh local campaign of one LTI controller (files written)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = order30_lti().save(Path(tmp) / "lti30")[0]
        spec = CampaignSpec(scenario_of(duration), (str(path),), runs, seed=0, chunk_size=chunk)
        start = time.perf_counter()
        run_campaign(Path(tmp) / "mc", spec, executor=LocalExecutor(threads=threads),
                     progress=False)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated s per run")
    parser.add_argument("--threads", type=int, default=available_cpus())
    parser.add_argument("--sizes", default="100,1000", help="lockstep batch sizes N")
    parser.add_argument("--single-runs", type=int, default=4)
    parser.add_argument("--campaign-runs", type=int, default=1000)
    parser.add_argument("--campaign-duration", type=float, default=10.0)
    parser.add_argument("--campaign-chunk", type=int, default=200)
    parser.add_argument("--campaign-repeats", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    scenario, sizes = scenario_of(args.duration), [int(s) for s in args.sizes.split(",")]
    workers = args.threads
    executor = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
    loops = {"single runner": lambda: single(scenario, args.single_runs),
             f"process pool ({workers} procs)": lambda: pool(
                 scenario, 2 * workers * args.single_runs, workers, executor)}
    for n in sizes:
        loops[f"bare Batch.step N={n}"] = lambda n=n: bare(scenario, n, args.threads)
        loops[f"lockstep LTI N={n}"] = lambda n=n: lockstep(scenario, n, args.threads)
    list(executor.map(_one, [(scenario_of(0.05), 0)] * workers))  # warm the pool
    lockstep(scenario_of(0.05), 4, args.threads)  # warm up: imports, scene compilation
    single(scenario_of(0.05), 1)
    samples: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(args.repeats):  # interleaved, so load drift hits every loop alike
        for name, fn in loops.items():
            samples[name].append(fn())
    executor.shutdown()
    med = {k: statistics.median(v) for k, v in samples.items()}
    ratios = {f"lockstep/bare N={n}": med[f"lockstep LTI N={n}"] / med[f"bare Batch.step N={n}"]
              for n in sizes}
    ratios["lockstep N=max / process pool"] = (med[f"lockstep LTI N={max(sizes)}"]
                                               / med[f"process pool ({workers} procs)"])
    ratios["lockstep N=max / single"] = med[f"lockstep LTI N={max(sizes)}"] / med["single runner"]
    walls = [campaign(args.campaign_runs, args.campaign_duration, args.threads,
                      args.campaign_chunk) for _ in range(args.campaign_repeats)]
    result = {
        "machine": f"{platform.machine()}, {available_cpus()} CPUs usable, "
                   f"load {os.getloadavg()[0]:.2f}, python {platform.python_version()}",
        "mujoco": mujoco.__version__, "threads": args.threads, "duration_s": args.duration,
        "repeats": args.repeats, "system_steps_per_s_median": med,
        "samples": samples, "ratios": ratios,
        "campaign": {"runs": args.campaign_runs, "duration_s": args.campaign_duration,
                     "chunk": args.campaign_chunk, "wall_s": walls,
                     "wall_s_median": statistics.median(walls),
                     "system_steps_per_s": args.campaign_runs * args.campaign_duration * 1e3
                     / statistics.median(walls)},
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(result["machine"], f"threads={args.threads}")
    for name, value in med.items():
        spread = f"{min(samples[name]):.0f}..{max(samples[name]):.0f}"
        print(f"{name:28s} {value:12.0f} system-steps/s  ({spread})")
    for name, value in ratios.items():
        print(f"{name:34s} {value:6.2f}")
    print(f"campaign {args.campaign_runs} x {args.campaign_duration} s: "
          f"{np.round(walls, 1).tolist()} s (median {statistics.median(walls):.1f} s)")


if __name__ == "__main__":
    main()
