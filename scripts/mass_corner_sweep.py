"""Sweep controllers over the mass/inertia corners of the +-20 % plant family on ``paper``.

What it shows
-------------
The paper's robustness claim at its extremes: the simulated arm's link masses and rotational
inertias are fixed at the corners of the family the designs were certified for, each link's
factor in {0.8, 1.2} (the same factor for mass and inertia of a link), instead of drawn at
random. ``--corners all`` runs the 2^3 = 8 corners plus nominal (all 1); ``--corners uniform``
only the two uniform corners (0.8, 0.8, 0.8), (1.2, 1.2, 1.2) plus nominal. Everything else is
the ``paper`` scenario (disturbance, torque limits, sensor noise, obstacle-position error from
``--seed``), so the rows differ only in the plant. Each run is
:func:`testbed.runner.simulate`; the table reports tracking RMSE and min h, the barrier
h = ||p_e - c_o|| - (R_o + d_s) against the true obstacle: h < 0 means the safety distance was
violated. With the stored designs, ``dsa_mu`` keeps h >= 0 at every corner while ``mu`` (no
safety channel) enters the safety ring; both command joint velocities, which the actuators'
velocity loops track, so the corners move RMSE and min h only slightly.

How to run
----------
::

    python scripts/mass_corner_sweep.py                     # dsa_mu and mu, 9 corners, 7 s
    python scripts/mass_corner_sweep.py --controllers dsa_mu,mu_cbf,ctc --corners uniform
    python scripts/mass_corner_sweep.py --duration 3        # shorter (obstacle passed at ~2 s)

One 7 s run takes about a second on one core: the defaults (18 runs) finish in ~20 s.

What it writes
--------------
Under ``--out`` (default ``out/mass_corner_sweep``):

* ``corners.csv`` -- one row per (corner, controller): corner label, the three link factors,
  controller, rmse_m, max_error_m, min_h_m, min_clearance_m, safety_violation, collision,
  diverged;
* ``corners.json`` -- the same rows plus the settings (seed, duration, corner set);
* ``corners.png`` -- RMSE [mm] and min h [mm] against the corner, one series per controller.

It prints the table.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # no display: keep MuJoCo off GLFW

import argparse  # noqa: E402
import csv  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from controllers.registry import make_controller  # noqa: E402
from testbed.runner import simulate  # noqa: E402
from testbed.scenarios import Scenario, resolve_scenario  # noqa: E402

#: Factor of every link at the low and high corners (the paper's +-20 % family).
LOW, HIGH = 0.8, 1.2
#: Metrics copied into the table, in order.
COLUMNS = ("rmse_m", "max_error_m", "min_h_m", "min_clearance_m", "safety_violation",
           "collision", "diverged")

Corner = tuple[float, float, float]


def corners(which: str) -> list[Corner]:
    """Nominal first, then the corners: ``uniform`` (2) or ``all`` (8, link 1 slowest)."""
    if which == "uniform":
        extremes: list[Corner] = [(LOW, LOW, LOW), (HIGH, HIGH, HIGH)]
    elif which == "all":
        extremes = [(a, b, c) for a, b, c in itertools.product((LOW, HIGH), repeat=3)]
    else:
        raise ValueError(f"corners must be 'all' or 'uniform', got {which!r}")
    return [(1.0, 1.0, 1.0), *extremes]


def label(corner: Corner) -> str:
    """``nominal`` or the factors joined by ``/`` (``0.8/1.2/0.8``)."""
    return "nominal" if corner == (1.0, 1.0, 1.0) else "/".join(f"{v:g}" for v in corner)


def corner_scenario(corner: Corner, duration_s: float | None = None) -> Scenario:
    """``paper`` with mass and inertia of link i fixed at ``corner[i]`` (optionally cut) [s]."""
    factors = json.dumps([float(v) for v in corner])
    sets = [f"mass_scale={factors}", f"inertia_scale={factors}",
            f"name=paper_corner_{label(corner).replace('/', '_')}"]
    if duration_s is not None:
        sets.append(f"duration={float(duration_s)!r}")
    return resolve_scenario("paper", sets=sets)


def sweep(names: Sequence[str], which: str, duration_s: float | None,
          seed: int) -> list[dict[str, Any]]:
    """One table row per (corner, controller), corners in :func:`corners` order."""
    rows = []
    for corner in corners(which):
        scenario = corner_scenario(corner, duration_s)
        for name in names:
            metrics = simulate(scenario, make_controller(name), seed).metrics
            rows.append({"corner": label(corner), "link1": corner[0], "link2": corner[1],
                         "link3": corner[2], "controller": name,
                         **{k: metrics[k] for k in COLUMNS}})
    return rows


def plot(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """RMSE and min h [mm] against the corner, one marker series per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r["corner"] for r in rows))
    fig, (ax_e, ax_h) = plt.subplots(2, 1, figsize=(max(6.0, 0.8 * len(labels)), 5.5),
                                     sharex=True)
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = {r["corner"]: r for r in rows if r["controller"] == name}
        x = [i for i, c in enumerate(labels) if c in mine]
        ax_e.plot(x, [1e3 * mine[labels[i]]["rmse_m"] for i in x], "o-", label=name)
        ax_h.plot(x, [1e3 * mine[labels[i]]["min_h_m"] for i in x], "o-", label=name)
    ax_h.axhline(0.0, color="r", lw=0.8, ls="--", label="h = 0 (safety distance)")
    if all(r["rmse_m"] > 0 for r in rows):
        ax_e.set_yscale("log")  # RMSEs of different designs differ by orders of magnitude
    ax_e.set_ylabel("tracking RMSE [mm]")
    ax_h.set_ylabel("min h [mm]")
    ax_h.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
    ax_h.set_xlabel("link mass = inertia factors (link 1/2/3)")
    ax_e.set_title("paper scenario at the mass/inertia corners")
    for ax in (ax_e, ax_h):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{1e3 * value:.3f}"
    return str(value)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--controllers", default="dsa_mu,mu",
                        help="comma-separated registered names (default dsa_mu,mu)")
    parser.add_argument("--corners", choices=("all", "uniform"), default="all",
                        help="all: the 8 corners + nominal; uniform: 2 corners + nominal")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time [s] (default: paper's 7 s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="realization seed: noise, obstacle belief (default 0)")
    parser.add_argument("--out", type=Path, default=Path("out/mass_corner_sweep"),
                        help="output directory (default out/mass_corner_sweep)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for name in names:
        make_controller(name)  # fail on a bad name before running anything

    rows = sweep(names, args.corners, args.duration, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "corners.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    settings = {"scenario": "paper", "seed": args.seed, "corners": args.corners,
                "duration_s": args.duration or corner_scenario((1.0, 1.0, 1.0)).duration_s,
                "controllers": names}
    (args.out / "corners.json").write_text(
        json.dumps({"settings": settings, "rows": rows}, indent=2) + "\n")
    plot(rows, args.out / "corners.png")

    header = ("corner", "controller", "RMSE [mm]", "min h [mm]", "violated")
    table = [header] + [(r["corner"], r["controller"], _fmt(r["rmse_m"]), _fmt(r["min_h_m"]),
                         _fmt(r["safety_violation"])) for r in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(header))]
    print(f"paper at the mass/inertia corners, seed {args.seed}, {settings['duration_s']:g} s")
    for line in table:
        print("  ".join(cell.rjust(w) for cell, w in zip(line, widths, strict=True)))
    print(f"written: {args.out / 'corners.csv'}, corners.json, corners.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
