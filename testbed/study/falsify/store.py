"""The falsifier's files: a search as plain data, written into its folder and read back.

In the output folder: ``worst.toml`` (the worst case, a scenario ``run --scenario-file``
replays exactly), ``falsify.json`` (everything, :func:`result_dict`), ``trace.csv`` (one row
per simulation, :mod:`testbed.study.falsify.trace`), ``convergence.png``
(:mod:`testbed.study.falsify.figure`) and ``falsify.md`` (:mod:`testbed.study.falsify.summary`).
:func:`load_results` reads the stored searches back.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from testbed.campaign.manifest import json_text
from testbed.campaign.pins import code_pin
from testbed.campaign.signals import check_together, named_run, run_id_line, write_together
from testbed.study.falsify.figure import convergence_figure
from testbed.study.falsify.search import OBJECTIVES, FalsifyResult
from testbed.study.falsify.space import check_replayable, scenario_toml
from testbed.study.falsify.summary import markdown
from testbed.study.falsify.trace import running_worst, write_trace_csv

WORST_TOML, FALSIFY_JSON, TRACE_CSV = "worst.toml", "falsify.json", "trace.csv"
CONVERGENCE_PNG, FALSIFY_MD = "convergence.png", "falsify.md"


def replay_command(result: FalsifyResult, out: Path) -> str:
    """The command line that replays the worst case."""
    seed = result.space.noise_seed
    return (f"python -m testbed run --scenario-file {out / WORST_TOML} --controller "
            f"{result.controller}" + (f" --seed {seed}" if seed else ""))


def _difference(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def result_dict(result: FalsifyResult, out: Path) -> dict[str, Any]:
    """Plain data of a search (JSON-ready; the objective in its metric's SI unit)."""
    sign = OBJECTIVES[result.objective][1]
    search = result.search
    worst_search = running_worst([e.objective for e in search], sign)[-1]
    mc = dict(result.monte_carlo)
    if mc:
        mc["running_worst"] = running_worst(mc["objectives"], sign)
    return {
        "controller": result.controller, "scenario": result.space.base.to_dict(),
        "objective": result.objective, "metric": OBJECTIVES[result.objective][0],
        "optimizer": result.optimizer, "seed": result.seed, "budget": result.budget,
        "noise_seed": result.space.noise_seed, "noise": "held fixed (one realization seed)",
        "belief_sigmas": result.space.belief_sigmas,
        "disturbance_scale_range": list(result.space.disturbance_scale),
        "phase_range_rad": result.space.phase_range_rad,
        "dimensions": result.space.describe(),
        "simulations": {"search": len(search), "extra": len(result.evaluations) - len(search),
                        "replay": 1, "monte_carlo": mc.get("runs", 0)},
        "worst": {"index": result.worst.index, "source": result.worst.source,
                  "values": result.worst.values, "batched_objective": result.worst.objective,
                  "objective": result.replay_objective, "failure": result.worst.failure,
                  "batch_minus_replay": _difference(result.worst.objective,
                                                    result.replay_objective),
                  "metrics": result.replay_metrics},
        "worst_of_search": worst_search,
        "nominal_objective": next(e.objective for e in result.evaluations
                                  if e.source == "nominal"),
        "replay_command": replay_command(result, out),
        "evaluations": [vars(e) for e in result.evaluations],
        "monte_carlo": mc, "mu": result.mu, "wall_s": result.wall_s,
    }


def falsify_run_id(data: dict[str, Any]) -> str:
    """12 hex digits naming one search: its code, scenario, settings and every evaluation."""
    key = json.dumps({k: v for k, v in data.items() if k not in ("wall_s", "run_id")},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:12]


def write_falsify(result: FalsifyResult, out: str | Path) -> dict[str, Any]:
    """Write every file of a search into ``out`` as one set; returns the JSON data.

    The files are replaced together (:func:`testbed.campaign.signals.write_together`): an
    interrupted rewrite leaves the previous search's files, never a mix. Each names the run.
    """
    out = Path(out)
    data = result_dict(result, out)
    data["code"] = code_pin()
    data["run_id"] = rid = falsify_run_id(data)
    text = scenario_toml(result.worst_scenario, [
        f"Worst case of {result.controller} found by falsification ({result.optimizer}, seed "
        f"{result.seed}, {len(result.search)} simulations): {data['metric']} = "
        f"{result.replay_objective!r}", f"Replay: {data['replay_command']}", run_id_line(rid)])
    check_replayable(result.worst_scenario, text)
    body = json_text(data, indent=1)  # non-finite numbers as null, named under "nonfinite"
    write_together(out, {
        WORST_TOML: lambda p: p.write_text(text, encoding="utf-8"),
        FALSIFY_JSON: lambda p: p.write_text(body, encoding="utf-8"),
        TRACE_CSV: lambda p: write_trace_csv(data, p),
        CONVERGENCE_PNG: lambda p: convergence_figure(data, p),
        FALSIFY_MD: lambda p: p.write_text(f"{markdown(data)}\n{run_id_line(rid)}\n",
                                           encoding="utf-8"),
    }, rid)
    return data


def _read_one(folder: Path) -> dict[str, Any]:
    """One stored search, refused if its files are not one complete set."""
    data: dict[str, Any] = json.loads((folder / FALSIFY_JSON).read_text(encoding="utf-8"))
    check_together(folder, {FALSIFY_JSON: data.get("run_id"),
                            WORST_TOML: named_run(folder / WORST_TOML),
                            FALSIFY_MD: named_run(folder / FALSIFY_MD)})
    return data


def load_results(root: str | Path) -> list[dict[str, Any]]:
    """Every ``falsify.json`` under ``root`` (``root/falsify.json`` or ``root/*/falsify.json``).

    Raises
    ------
    TestbedError
        A search's files are a mix of two runs, or a rewrite of them was cut short.

    """
    root = Path(root)
    paths = [root / FALSIFY_JSON] if (root / FALSIFY_JSON).is_file() else sorted(
        root.glob(f"*/{FALSIFY_JSON}"))
    return [_read_one(p.parent) for p in paths]
