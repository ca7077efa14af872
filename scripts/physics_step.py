"""Does the physics step matter? Every design at two ``physics.substeps``, paired by seed.

For each controller, the same campaign seeds run at ``--base`` substeps per 1 ms control
period (default 2: 0.5 ms) and at ``--candidate`` (default 1: one 1 ms step), as two stored,
resumable campaigns under ``--out``. Reported per controller: the mean RMSE and min h at the
base step, the paired mean difference (candidate - base) with its standard error, the Monte
Carlo standard error of the base mean itself (what the difference is judged against), the
largest per-seed difference, the violation counts at both steps and the seeds whose verdict
flips, and the wall time of each campaign.

Usage: ``python scripts/physics_step.py --out physics_step/ [--runs 1000]
[--controllers dsa_mu,mu,...] [--base 2 --candidate 1] [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from testbed.campaign.run import CampaignSpec, LocalExecutor, read_results, run_campaign
from testbed.scenarios import Physics, resolve_scenario

#: The paper regime's designs at their registry knobs (the Table V set and the safety designs).
CONTROLLERS = ("pd", "ctc", "hinf", "mu", "dsa_mu", "dsa_mu_task", "dsa_mu_literal", "mu_cbf",
               "mu_cbf_aw", "mu_proj", "pd_repulsive", "mpc", "mpc_task")


def campaign_rows(out: Path, controller: str, substeps: int, runs: int, seed: int,
                  scenario_name: str) -> tuple[dict[str, np.ndarray], float]:
    """The campaign's RMSE and min h per run (seed order) [m], and its wall time [s]."""
    base = resolve_scenario(scenario_name)
    scenario = dataclasses.replace(base, physics=Physics(substeps))
    where = out / f"{controller}-substeps{substeps}"
    spec = CampaignSpec(scenario, (controller,), runs, seed)
    start = time.perf_counter()
    run_campaign(where, spec, resume=(where / "campaign.json").exists(),
                 executor=LocalExecutor(), progress=False)
    wall = time.perf_counter() - start
    rows = read_results(where).to_pylist()
    return ({key: np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
             for key in ("rmse_m", "min_h_m")}, wall)


def compare(out: Path, controller: str, args: argparse.Namespace) -> dict[str, Any]:
    """One controller's paired comparison (numbers in mm)."""
    a, wall_a = campaign_rows(out, controller, args.base, args.runs, args.seed, args.scenario)
    b, wall_b = campaign_rows(out, controller, args.candidate, args.runs, args.seed,
                              args.scenario)
    result: dict[str, Any] = {"controller": controller, "runs": args.runs,
                              "wall_s": {"base": wall_a, "candidate": wall_b}}
    for key in ("rmse_m", "min_h_m"):
        ok = np.isfinite(a[key]) & np.isfinite(b[key])
        diff = (b[key] - a[key])[ok] * 1e3
        result[key.replace("_m", "_mm")] = {
            "base_mean": float(np.mean(a[key][ok]) * 1e3),
            "mean_diff": float(diff.mean()),
            "diff_se": float(diff.std(ddof=1) / math.sqrt(diff.size)),
            "base_mc_se": float(np.std(a[key][ok] * 1e3, ddof=1) / math.sqrt(diff.size)),
            "max_abs_diff": float(np.abs(diff).max()),
        }
    va, vb = ~(a["min_h_m"] >= 0), ~(b["min_h_m"] >= 0)
    result["violations"] = {"base": int(va.sum()), "candidate": int(vb.sum()),
                            "flipped": int(np.sum(va != vb))}
    return result


def main() -> None:
    """Run every controller's pair of campaigns and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--base", type=int, default=2)
    parser.add_argument("--candidate", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = [compare(args.out, name, args) for name in args.controllers.split(",")]
    (args.out / "physics_step.json").write_text(json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"| controller | runs | RMSE [mm] | d RMSE (SE) | MC SE | min h [mm] | d min h (SE) "
          f"| MC SE | max abs d min h | violations {args.base} / {args.candidate} (flipped) "
          f"| wall {args.base} / {args.candidate} [s] |")
    print("|---" * 11 + "|")
    for r in results:
        e, h, v, w = r["rmse_mm"], r["min_h_mm"], r["violations"], r["wall_s"]
        print(f"| {r['controller']} | {r['runs']} | {e['base_mean']:.3f} | "
              f"{e['mean_diff']:+.5f} ({e['diff_se']:.5f}) | {e['base_mc_se']:.4f} | "
              f"{h['base_mean']:.3f} | {h['mean_diff']:+.5f} ({h['diff_se']:.5f}) | "
              f"{h['base_mc_se']:.4f} | {h['max_abs_diff']:.4f} | {v['base']} / "
              f"{v['candidate']} ({v['flipped']}) | {w['base']:.0f} / {w['candidate']:.0f} |")


if __name__ == "__main__":
    main()
