"""Benchmark: microseconds per 1 ms control step of the bare physics and the closed loops.

Three loops on the `paper` scenario, each timed over a whole run, repeated, median reported:
1. bare physics: the runner's stepping (mj_step1, mj_step2, remaining substeps) with a constant
   command, no controller, no logging;
2. the closed loop (``testbed.runner.simulate``) with the LTI executor, order 30;
3. the closed loop with computed-torque control.
Ratios are against the bare loop measured in the same run. Also reports the render time per
frame at 640x480 (if rendering is available).

Usage: ``python scripts/bench_sim.py [--repeats 7] [--duration 7]``
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import dataclasses
import json
import platform
import statistics
import time

import mujoco
import numpy as np

from controllers.baselines import ComputedTorque
from controllers.lti.executor import LTIController  # noqa: E402
from controllers.lti.spec import LTISpec  # noqa: E402
from testbed.arm.model import substeps
from testbed.arm.reference import sample_trajectory
from testbed.runner import simulate
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS, Scenario


def order30_lti(seed: int = 0) -> LTISpec:
    """A stable random order-30 controller on tracking error and reference velocity."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(30, 30))
    a *= 0.95 / np.max(np.abs(np.linalg.eigvals(a)))
    return LTISpec(
        A=a, B=1e-3 * rng.normal(size=(30, 6)), C=1e-3 * rng.normal(size=(3, 30)),
        D=np.hstack([20 * np.eye(3), np.zeros((3, 3))]), dt=1e-3, name="lti30",
        command_level="velocity", inputs=("tracking_error", "reference_velocity"),
        feedforward="reference_velocity",
    )


def bare_loop(scenario: Scenario, seed: int) -> float:
    """Seconds per control step of the physics alone."""
    model = make_plant(scenario, scenario.realize(seed), "velocity")
    data = mujoco.MjData(model)
    n = int(round(scenario.duration_s / 1e-3))
    n_sub = substeps(model)
    traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
    data.qpos[:] = traj.q[0]
    mujoco.mj_forward(model, data)
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step1(model, data)
        mujoco.mj_step2(model, data)
        for _ in range(n_sub - 1):
            mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / n


def closed_loop(scenario: Scenario, make, seed: int) -> float:
    """Seconds per control step of the runner's closed loop (incl. logging, metrics)."""
    n = int(round(scenario.duration_s / 1e-3))
    traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
    start = time.perf_counter()
    simulate(scenario, make(), seed, reference=traj)
    return (time.perf_counter() - start) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--duration", type=float, default=7.0)
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    base = SCENARIOS.get("paper")
    scenario = dataclasses.replace(
        base, duration_s=args.duration, settle_window_s=(0.0, args.duration)
    )
    spec = order30_lti()
    loops = {
        "bare physics": lambda: bare_loop(scenario, 0),
        "closed loop, LTI order 30": lambda: closed_loop(scenario, lambda: LTIController(spec), 0),
        "closed loop, CTC": lambda: closed_loop(scenario, ComputedTorque, 0),
    }
    for fn in loops.values():  # warm up (compilation caches, imports)
        fn()
    samples: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(args.repeats):  # interleave so drift hits every loop alike
        for name, fn in loops.items():
            samples[name].append(fn() * 1e6)
    medians = {k: statistics.median(v) for k, v in samples.items()}
    bare = medians["bare physics"]
    result = {
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "mujoco": mujoco.__version__,
        "physics_substeps": substeps(make_plant(scenario, scenario.realize(0), "velocity")),
        "repeats": args.repeats,
        "us_per_step_median": medians,
        "ratio_to_bare": {k: v / bare for k, v in medians.items()},
    }
    try:
        from testbed.media.render import render_time_per_frame

        result["render_ms_per_frame_640x480"] = render_time_per_frame()
    except Exception as exc:  # noqa: BLE001 - rendering is optional in the benchmark
        result["render_ms_per_frame_640x480"] = f"unavailable: {exc}"
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{'loop':28s} {'us/step (median)':>18s} {'x bare':>8s}")
    for name, value in medians.items():
        print(f"{name:28s} {value:18.2f} {value / bare:8.2f}")
    print(f"render 640x480: {result['render_ms_per_frame_640x480']} ms/frame")


if __name__ == "__main__":
    main()
