"""Benchmark: every campaign path against MuJoCo's native ``mujoco.rollout`` of the same runs.

The limit here is the physics itself. ``mujoco.rollout.rollout`` steps the same N perturbed
plants (one ``MjModel`` per realization, as the campaign builds them) for the same number of
physics steps, at the scenario's timestep, in C on a thread pool, open loop: the servos get the
reference's joint velocity and the joints the scenario's disturbance torque, so the arm moves
as in the closed loop. Against it, in the same process and interleaved:

- ``campaign``: ``run_campaign`` on the local process pool, files written (the default chunk
  and ``--chunk``), from the spec to the Parquet parts;
- ``lockstep``: ``batch_metrics`` in this process (one lockstep batch of N runs), metrics
  included;
- ``bare Batch.step``: the lockstep loop's own physics call with a constant command.

Reported: medians of ``--repeats`` runs, wall seconds and the ratio to the rollout measured in
the same repeat. The rollout's models are built outside its timing (the campaign builds its
own inside); their build time is reported separately.

Usage: ``python scripts/bench/bench_rollout.py [--runs 400] [--duration 7] [--repeats 3]
[--controller dsa_mu] [--substeps 2] [--threads 2] [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
from mujoco import rollout

from controllers.registry import make_controller
from testbed.arm.model import actuator_ids
from testbed.arm.reference import sample_trajectory
from testbed.campaign.run import CampaignSpec, LocalExecutor, available_cpus, run_campaign
from testbed.runner.batched import batch_metrics
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS, Physics, Scenario


def scenario_of(duration: float, substeps: int) -> Scenario:
    """``paper`` shortened to ``duration`` [s] at ``substeps`` physics steps per period."""
    base = SCENARIOS.get("paper")
    lo, hi = base.settle_window_s
    window = (lo, hi) if hi <= duration else (0.0, duration)
    return dataclasses.replace(base, duration_s=duration, settle_window_s=window,
                               physics=Physics(substeps))


class NativeRollout:
    """``mujoco.rollout`` of the campaign's runs: models, start state and open-loop inputs."""

    def __init__(self, scenario: Scenario, seeds: list[int], threads: int) -> None:
        self.models = [make_plant(scenario, scenario.realize(s), "velocity") for s in seeds]
        base = self.models[0]
        self.data = [mujoco.MjData(base) for _ in range(threads)]
        traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
        n_sub = int(round(1e-3 / base.opt.timestep))
        periods = len(traj.t) - 1
        self.nstep = periods * n_sub
        data = mujoco.MjData(base)
        data.qpos[:3] = traj.q[0]
        mujoco.mj_forward(base, data)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(base, spec))
        mujoco.mj_getState(base, data, state, spec)
        self.initial = np.tile(state, (len(seeds), 1))
        self.control_spec = (mujoco.mjtState.mjSTATE_CTRL.value
                             | mujoco.mjtState.mjSTATE_QFRC_APPLIED.value)
        ctrl = np.zeros((periods, base.nu))
        ctrl[:, actuator_ids(base, "velocity")] = traj.qdot[:periods]
        qfrc = np.zeros((periods, base.nv))
        qfrc[:, :3] = scenario.disturbance.torque(traj.t[:periods])
        per_period = np.concatenate([ctrl, qfrc], axis=1)
        self.control = np.repeat(per_period, n_sub, axis=0)[None]  # tiled over the runs

    def __call__(self, block: int = 50) -> float:
        """Wall time [s] of the rollout of every run (``block`` runs per call, bounded memory)."""
        start = time.perf_counter()
        for lo in range(0, len(self.models), block):
            models = self.models[lo : lo + block]
            rollout.rollout(models, self.data, self.initial[lo : lo + block], self.control,
                            control_spec=self.control_spec, persistent_pool=True)
        return time.perf_counter() - start


def bare_batch(scenario: Scenario, seeds: list[int], threads: int) -> float:
    """Wall time [s] of ``Batch.step()`` alone over the same plants and physics steps."""
    model = make_plant(scenario, scenario.realize(seeds[0]), "velocity")
    batch = mujoco.batch.Batch(model, len(seeds), nthread=threads)
    qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
    batch.reset()
    traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
    qpos[:, :3] = traj.q[0]
    ctrl[:, :3] = traj.qdot[-1]
    batch.forward()
    n_sub = int(round(1e-3 / model.opt.timestep))
    start = time.perf_counter()
    for _ in range(len(traj.t) - 1):
        batch.step(nstep=n_sub)
    return time.perf_counter() - start


def lockstep(scenario: Scenario, controller: str, seeds: list[int], threads: int) -> float:
    """Wall time [s] of one in-process lockstep batch of every run, metrics included."""
    start = time.perf_counter()
    batch_metrics(scenario, make_controller(controller), seeds, nthread=threads)
    return time.perf_counter() - start


def campaign(scenario: Scenario, controller: str, runs: int, threads: int,
             chunk: int | None) -> float:
    """Wall time [s] of a fresh local campaign (process pool, Parquet parts written)."""
    with tempfile.TemporaryDirectory() as tmp:
        spec = CampaignSpec(scenario, (controller,), runs, seed=0,
                            **({} if chunk is None else {"chunk_size": chunk}))
        start = time.perf_counter()
        run_campaign(Path(tmp) / "mc", spec, executor=LocalExecutor(threads=threads),
                     progress=False)
        return time.perf_counter() - start


def main() -> None:
    """Parse the options, time every path interleaved, print medians and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=400)
    parser.add_argument("--duration", type=float, default=7.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--controller", default="dsa_mu")
    parser.add_argument("--substeps", type=int, default=Physics().substeps)
    parser.add_argument("--threads", type=int, default=available_cpus())
    parser.add_argument("--chunk", type=int, default=200, help="the second campaign's chunk")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    scenario = scenario_of(args.duration, args.substeps)
    seeds = CampaignSpec(scenario, (args.controller,), args.runs).seeds()
    build = time.perf_counter()
    native = NativeRollout(scenario, seeds, args.threads)
    build = time.perf_counter() - build
    default_chunk = CampaignSpec(scenario, (args.controller,), args.runs).chunk_size
    paths: dict[str, Callable[[], float]] = {
        "mujoco.rollout": native,
        "bare Batch.step": lambda: bare_batch(scenario, seeds, args.threads),
        "lockstep (in process)": lambda: lockstep(scenario, args.controller, seeds,
                                                  args.threads),
        f"campaign, default chunk ({default_chunk})": lambda: campaign(
            scenario, args.controller, args.runs, args.threads, None),
        f"campaign, chunk {args.chunk}": lambda: campaign(
            scenario, args.controller, args.runs, args.threads, args.chunk),
    }
    native(block=2)  # warm up the thread pool
    samples: dict[str, list[float]] = {k: [] for k in paths}
    ratios: dict[str, list[float]] = {k: [] for k in paths}
    for _ in range(args.repeats):  # interleaved: load drift hits every path alike
        walls = {name: fn() for name, fn in paths.items()}
        for name, wall in walls.items():
            samples[name].append(wall)
            ratios[name].append(wall / walls["mujoco.rollout"])
    result = {
        "machine": f"{platform.machine()}, {available_cpus()} CPUs usable, "
                   f"load {os.getloadavg()[0]:.2f}, python {platform.python_version()}",
        "mujoco": mujoco.__version__, "runs": args.runs, "duration_s": args.duration,
        "substeps": args.substeps, "threads": args.threads, "controller": args.controller,
        "rollout_model_build_s": build, "wall_s": samples,
        "wall_s_median": {k: statistics.median(v) for k, v in samples.items()},
        "x_rollout_median": {k: statistics.median(v) for k, v in ratios.items()},
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{result['machine']}; {args.runs} runs x {args.duration} s, {args.controller}, "
          f"substeps {args.substeps}, {args.threads} threads, {args.repeats} repeats")
    for name in paths:
        print(f"{name:34s} {result['wall_s_median'][name]:8.2f} s   "
              f"x rollout {result['x_rollout_median'][name]:5.2f}   "
              f"({', '.join(f'{v:.1f}' for v in samples[name])})")
    print(f"(rollout models built in {build:.1f} s, outside its timing)")


if __name__ == "__main__":
    main()
