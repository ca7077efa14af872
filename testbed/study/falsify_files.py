"""The falsifier's files, and the report's falsification section.

In the output folder: ``worst.toml`` (the worst case, a scenario ``run --scenario-file``
replays exactly), ``falsify.json`` (everything), ``trace.csv`` (one row per simulation),
``convergence.png`` (worst objective against simulations, beside the Monte Carlo's running
worst) and ``falsify.md`` (the summary). :func:`falsification_section` renders, per
controller, the worst min h found beside the Monte Carlo minimum.
"""

from __future__ import annotations

import csv
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from testbed.study import fmt  # noqa: E402
from testbed.study.falsify import OBJECTIVES, FalsifyResult  # noqa: E402
from testbed.study.falsify_space import check_replayable, scenario_toml  # noqa: E402

WORST_TOML, FALSIFY_JSON, TRACE_CSV = "worst.toml", "falsify.json", "trace.csv"
CONVERGENCE_PNG, FALSIFY_MD = "convergence.png", "falsify.md"


def replay_command(result: FalsifyResult, out: Path) -> str:
    """The command line that replays the worst case."""
    seed = result.space.noise_seed
    return (f"python -m testbed run --scenario-file {out / WORST_TOML} --controller "
            f"{result.controller}" + (f" --seed {seed}" if seed else ""))


def _running(values: Sequence[float | None], sign: float) -> list[float | None]:
    """Running worst (the minimum of sign * value, in value units)."""
    out, best = [], None
    for v in values:
        if v is not None and (best is None or sign * v < sign * best):
            best = v
        out.append(best)
    return out


def _difference(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def result_dict(result: FalsifyResult, out: Path) -> dict[str, Any]:
    """Plain data of a search (JSON-ready)."""
    sign = OBJECTIVES[result.objective][1]
    search = result.search
    worst_search = _running([e.objective for e in search], sign)[-1]
    mc = dict(result.monte_carlo)
    if mc:
        mc["running_worst"] = _running(mc["objectives"], sign)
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


def _trace_csv(data: dict[str, Any], path: Path) -> None:
    names = [d["name"] for d in data["dimensions"]]
    sign = OBJECTIVES[data["objective"]][1]
    search = [e for e in data["evaluations"] if e["source"] == "search"]
    worst = dict(zip((e["index"] for e in search), _running([e["objective"] for e in search],
                                                            sign), strict=True))
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "generation", "source", data["metric"], "worst_so_far", "failure",
                    *names])
        for e in data["evaluations"]:
            w.writerow([e["index"], e["generation"], e["source"], repr(e["objective"]),
                        repr(worst.get(e["index"])), e["failure"] or "",
                        *(repr(e["values"][n]) for n in names)])


def _plot(data: dict[str, Any], path: Path) -> None:
    scale, unit = (1e3, "mm")
    search = [e for e in data["evaluations"] if e["source"] == "search"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ys = [np.nan if e["objective"] is None else scale * e["objective"] for e in search]
    n = np.arange(1, len(search) + 1)
    ax.plot(n, ys, ".", color="0.6", ms=3, label="each candidate")
    sign = OBJECTIVES[data["objective"]][1]
    run = _running([e["objective"] for e in search], sign)
    ax.step(n, [np.nan if v is None else scale * v for v in run], where="post",
            label=f"{data['optimizer']} worst so far")
    mc = data["monte_carlo"]
    if mc:
        m = np.arange(1, mc["runs"] + 1)
        ax.step(m, [np.nan if v is None else scale * v for v in mc["running_worst"]],
                where="post", label="Monte Carlo worst so far")
    for key, style, label in (("nominal_objective", ":", "nominal draw"),):
        if data[key] is not None:
            ax.axhline(scale * data[key], ls=style, color="k", lw=0.8, label=label)
    if data["mu"] and data["mu"].get("objective") is not None:
        ax.axhline(scale * data["mu"]["objective"], ls="--", color="tab:red", lw=0.8,
                   label="mu worst Delta, mapped")
    if data["objective"] == "min_h":
        ax.axhline(0.0, color="k", lw=1.2)
    ax.set_xlabel("simulations")
    ax.set_ylabel(f"{data['metric'].removesuffix('_m')} [{unit}]")
    ax.set_title(f"Falsification of {data['controller']} on {data['scenario']['name']}")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(data: dict[str, Any]) -> str:
    """The summary of one search."""
    w, mc, sims = data["worst"], data["monte_carlo"], data["simulations"]
    lines = [f"# Falsification of `{data['controller']}` on `{data['scenario']['name']}`", "",
             f"Objective {data['metric']} ({data['objective']}), {data['optimizer']}, seed "
             f"{data['seed']}, {sims['search']} simulations (+ {sims['extra']}: nominal draw"
             f"{', mu candidate' if data['mu'] else ''}); noise seed {data['noise_seed']} held "
             "fixed.", "",
             f"- worst found: {fmt.number(w['objective'], 1e3, 4)} mm (candidate {w['index']}, "
             f"{w['source']}); replay: `{data['replay_command']}`",
             f"- nominal draw: {fmt.number(data['nominal_objective'], 1e3, 4)} mm"]
    if mc:
        lines.append(f"- Monte Carlo worst of {mc['runs']} runs (campaign seed "
                     f"{mc['campaign_seed']}): {fmt.number(mc['worst_objective'], 1e3, 4)} mm")
    mu = data["mu"]
    if mu:
        lines.append(f"- mu worst Delta of `{mu['design']}` (mu upper {mu['mu_upper_peak']:.3g}, "
                     f"at {mu['omega_rad_s']:.3g} rad/s), mapped to mass scales (relative "
                     f"residual {mu['relative_residual']:.3f}): "
                     f"{fmt.number(mu['objective'], 1e3, 4)} mm; {mu['verdict']['note']}")
    lines += ["", "| dimension | range | worst |", "|---|---|---|"]
    for d in data["dimensions"]:
        lines.append(f"| {d['name']} | [{d['low']:.4g}, {d['high']:.4g}] {d['unit']} | "
                     f"{w['values'][d['name']]:.6g} |")
    return "\n".join(lines) + "\n"


def write_falsify(result: FalsifyResult, out: str | Path) -> dict[str, Any]:
    """Write every file of a search into ``out``; returns the JSON data."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = result_dict(result, out)
    text = scenario_toml(result.worst_scenario, [
        f"Worst case of {result.controller} found by falsification ({result.optimizer}, seed "
        f"{result.seed}, {len(result.search)} simulations): {data['metric']} = "
        f"{result.replay_objective!r}", f"Replay: {data['replay_command']}"])
    check_replayable(result.worst_scenario, text)
    (out / WORST_TOML).write_text(text, encoding="utf-8")
    (out / FALSIFY_JSON).write_text(json.dumps(data, indent=1) + "\n")
    _trace_csv(data, out / TRACE_CSV)
    _plot(data, out / CONVERGENCE_PNG)
    (out / FALSIFY_MD).write_text(markdown(data))
    return data


_HEADER = ["controller", "worst min h found [mm]", "simulations", "Monte Carlo min h [mm]",
           "runs", "campaign min h [mm]", "certificate"]
_TITLE = "Falsification: the worst case in the uncertainty box"
_NOTE = ("The worst min h the search found (CMA-ES over link mass/inertia scales, obstacle "
         "belief error, disturbance scale and phases; noise seed held fixed), beside the minimum "
         "of a Monte Carlo with the same number of simulations, and of a longer campaign where "
         "given. Certificate: whether the worst case is consistent with the certified design's "
         "mu < 1 (docs/falsification.md).")


def load_results(root: str | Path) -> list[dict[str, Any]]:
    """Every ``falsify.json`` under ``root`` (``root/falsify.json`` or ``root/*/falsify.json``)."""
    root = Path(root)
    paths = [root / FALSIFY_JSON] if (root / FALSIFY_JSON).is_file() else sorted(
        root.glob(f"*/{FALSIFY_JSON}"))
    return [json.loads(p.read_text()) for p in paths]


def falsification_table(results: Sequence[Mapping[str, Any]],
                        campaign_min: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The section as a report table: ``id``, ``title``, ``note``, ``headers``, ``rows``.

    Parameters
    ----------
    results : sequence of Mapping
        ``falsify.json`` contents, one per controller (objective ``min_h``).
    campaign_min : Mapping, optional
        A longer campaign's minimum min h per controller [m].

    """
    rows = []
    for r in results:
        mc = r.get("monte_carlo") or {}
        ext = (campaign_min or {}).get(r["controller"])
        rows.append([r["controller"], fmt.number(r["worst"]["objective"], 1e3, 4),
                     str(r["simulations"]["search"]),
                     fmt.number(mc.get("worst_objective"), 1e3, 4), str(mc.get("runs", "-")),
                     "-" if ext is None else fmt.number(ext, 1e3, 4),
                     "-" if not r.get("mu") else r["mu"]["verdict"]["note"].split(":")[0]])
    return {"id": "falsification", "title": _TITLE, "note": _NOTE, "headers": list(_HEADER),
            "rows": rows}


def falsification_section(results: Sequence[Mapping[str, Any]],
                          campaign_min: Mapping[str, float] | None = None) -> str:
    """Markdown: per controller, the worst min h found beside the Monte Carlo minimum."""
    t = falsification_table(results, campaign_min)
    lines = [f"## {t['title']}", "", t["note"], "", "| " + " | ".join(t["headers"]) + " |",
             "|" + "---|" * len(t["headers"])]
    lines += ["| " + " | ".join(row) + " |" for row in t["rows"]]
    return "\n".join(lines) + "\n"


def falsification_html(results: Sequence[Mapping[str, Any]],
                       campaign_min: Mapping[str, float] | None = None) -> str:
    """The same section as an HTML fragment (a heading, the note and a table)."""
    t = falsification_table(results, campaign_min)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t["headers"])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                   for row in t["rows"])
    return (f"<h2>{html.escape(t['title'])}</h2>\n<p>{html.escape(t['note'])}</p>\n"
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>\n")
