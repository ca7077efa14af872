"""Build a custom scenario in Python, run one controller on it, save its metrics and a video.

What it shows
-------------
How to make a scenario that is not in the registry without writing a file: start from the
registered ``paper`` scenario (every Sec. V effect: +-20 % plant, disturbance, torque limits,
sensor noise, obstacle-position error) and apply ``--set``-style overrides with
:func:`testbed.scenarios.resolve_scenario` -- here a heavy payload: every link's mass and
rotational inertia fixed at ``--mass-scale`` (default 1.2, the +20 % corner of the paper's
family) instead of sampled, and a shorter run. The scenario is validated by
:meth:`~testbed.scenarios.Scenario.from_dict` like any other. It is then run with
:func:`testbed.media.render.record_run`, the function behind ``python -m testbed run
--video``: :func:`testbed.runner.simulate` with a :class:`~testbed.media.render.VideoRecorder`
as ``frame_callback`` (the recorder renders from its own model copy, so the run and its metrics
are the same as without video).

How to run
----------
::

    python scripts/custom_scenario.py                       # dsa_mu, 3 s, mass x 1.2, video
    python scripts/custom_scenario.py --controller mu --mass-scale 0.8 --duration 7
    python scripts/custom_scenario.py --set disturbance.scale=2 --no-video

Rendering is offscreen (EGL, ``MUJOCO_GL=egl``; Mesa's llvmpipe works without a GPU), about
15 ms a 640 x 480 frame on a CPU: the defaults finish in a few seconds.

What it writes
--------------
Under ``--out`` (default ``out/custom_scenario``):

* ``scenario.json`` -- the resolved scenario (``Scenario.to_dict()``); run it again with
  ``python -m testbed run --scenario out/custom_scenario/scenario.json --controller dsa_mu``;
* ``metrics.json`` -- ``RunResult.metrics`` of the run (what ``python -m testbed run --out``
  writes): RMSE [m], min h [m] against the true obstacle, the realised mass/inertia factors, ...;
* ``run.mp4`` -- the video (unless ``--no-video``): camera ``top``, the reference circle in
  green, the last 3 s of the end-effector path in blue, the obstacle and its safety ring.

It prints the scenario's overrides and the main metrics.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering: before MuJoCo is imported

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

from controllers.registry import make_controller  # noqa: E402
from testbed.runner import simulate  # noqa: E402
from testbed.scenarios import Scenario, resolve_scenario  # noqa: E402

#: (metrics key, label, scale to the printed unit) of the printed summary.
SUMMARY = (
    ("rmse_m", "tracking RMSE [mm]", 1e3),
    ("max_error_m", "max tracking error [mm]", 1e3),
    ("min_h_m", "min h, true obstacle [mm]", 1e3),
    ("min_clearance_m", "min clearance [mm]", 1e3),
    ("safety_violation", "safety violated (h < 0)", None),
    ("collision", "collision", None),
    ("saturation_fraction", "torque-saturated steps [%]", 1e2),
    ("effort_tau_rms_nm", "RMS torque [N m]", 1.0),
    ("cpu_ms_mean", "controller time per step [ms]", 1.0),
)


def build_scenario(mass_scale: Sequence[float], inertia_scale: Sequence[float] | None,
                   duration_s: float, extra: Sequence[str] = (),
                   name: str = "paper_heavy") -> Scenario:
    """``paper`` with fixed link mass/inertia factors, cut to ``duration_s`` [s].

    Parameters
    ----------
    mass_scale, inertia_scale : sequence of 3 float
        Factors on links 1..3 (``inertia_scale`` defaults to ``mass_scale``).
    duration_s : float
        Simulated time [s]; the settle window is clipped into it.
    extra : sequence of str
        More ``KEY=VALUE`` overrides (``python -m testbed run --set`` syntax), applied last.
    name : str
        Name of the new scenario (it labels its results).

    """
    inertia = mass_scale if inertia_scale is None else inertia_scale
    sets = [
        f"mass_scale={json.dumps([float(v) for v in mass_scale])}",
        f"inertia_scale={json.dumps([float(v) for v in inertia])}",
        f"duration={float(duration_s)!r}",
        f"name={name}",
        *extra,
    ]
    return resolve_scenario("paper", sets=sets)


def _cell(value: object, scale: float | None) -> str:
    if isinstance(value, bool) or scale is None:
        return str(value)
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return f"{float(value) * scale:.4g}"  # type: ignore[arg-type]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", default="dsa_mu",
                        help="registered name or NAME.npz (default dsa_mu)")
    parser.add_argument("--seed", type=int, default=0,
                        help="realization seed: noise, obstacle belief (default 0)")
    parser.add_argument("--mass-scale", type=float, nargs=3, default=(1.2, 1.2, 1.2),
                        metavar=("M1", "M2", "M3"), help="link mass factors (default 1.2 1.2 1.2)")
    parser.add_argument("--inertia-scale", type=float, nargs=3, default=None,
                        metavar=("I1", "I2", "I3"), help="link inertia factors (default: mass)")
    parser.add_argument("--duration", type=float, default=3.0,
                        help="simulated time [s] (default 3; the obstacle is passed at ~2 s)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="more overrides, as for `python -m testbed run --set`")
    parser.add_argument("--no-video", action="store_true", help="skip the mp4")
    parser.add_argument("--out", type=Path, default=Path("out/custom_scenario"),
                        help="output directory (default out/custom_scenario)")
    args = parser.parse_args(argv)

    scenario = build_scenario(args.mass_scale, args.inertia_scale, args.duration, args.set)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scenario.json").write_text(json.dumps(scenario.to_dict(), indent=2) + "\n")
    print(f"scenario {scenario.name}: paper with mass x {list(scenario.uncertainty.mass_scale)}, "
          f"inertia x {list(scenario.uncertainty.inertia_scale)}, {scenario.duration_s:g} s"
          + (f", {', '.join(args.set)}" if args.set else ""))

    controller = make_controller(args.controller)
    if args.no_video:
        result = simulate(scenario, controller, args.seed)
    else:
        from testbed.media.render import record_run

        result, info = record_run(scenario, controller, args.seed, args.out / "run.mp4")
        print(f"video: {info.path} ({info.n_frames} frames, {info.width} x {info.height} px, "
              f"{info.render_ms_median:.1f} ms a frame)")
    (args.out / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")

    print(f"controller {result.controller}, seed {args.seed}"
          + (f": run failed: {result.failure}" if result.diverged else ""))
    for key, label, scale in SUMMARY:
        print(f"  {label:32s} {_cell(result.metrics[key], scale)}")
    print(f"written: {args.out / 'metrics.json'}, {args.out / 'scenario.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
