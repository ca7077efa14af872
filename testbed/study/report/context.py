"""The report's plain-data context and deterministic numbers, and :func:`write_report`.

:func:`build_context` turns a :class:`~testbed.study.reproduce.reproduction.Reproduction` into what
the renderer needs (tables as rows of strings, figure and video paths relative to the report, the
scenario, the formulation, versions, machine, stage times [s]); :func:`numbers` keeps only what
the seeds decide (no wall or CPU times), for ``numbers.json``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import sys
import time
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from testbed.study.fmt import jsonable
from testbed.study.frontier.matched.tables import answer as matched_answer
from testbed.study.report.layout import CONTEXT, FIGURE_TITLES, MANIFEST, NUMBERS, ROOT
from testbed.study.report.render import render_report
from testbed.study.report.tables import all_tables
from testbed.study.reproduce.reproduction import Reproduction


def dependency_versions(pyproject: Path = ROOT / "pyproject.toml") -> dict[str, str]:
    """{distribution: installed version} of every dependency in ``pyproject.toml``."""
    names: list[str]
    if pyproject.is_file():
        import tomllib

        names = list(tomllib.loads(pyproject.read_text())["project"]["dependencies"])
    else:
        names = [r for r in metadata.requires("dsamu-testbed") or [] if "extra ==" not in r]
    out = {"python": platform.python_version()}
    for spec in names:
        match = re.match(r"[A-Za-z0-9_.\-]+", spec)
        if not match:
            continue
        try:
            out[match.group(0)] = metadata.version(match.group(0))
        except metadata.PackageNotFoundError:
            out[match.group(0)] = "not installed"
    return out


def machine() -> dict[str, str]:
    """Platform, processor, CPU count (and the usable ones), rendering backend."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor() or "-", "cpu_count": str(os.cpu_count()),
            "usable_cpus": str(usable), "python": sys.version.split()[0],
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "-")}


def _timing_free(value: Any) -> Any:
    """``value`` without wall-time and CPU-time fields (recursively)."""
    if isinstance(value, Mapping):
        return {k: _timing_free(v) for k, v in value.items()
                if not (k.startswith("cpu") or "wall" in k or k.startswith("campaign_cpu")
                        or k.endswith("render_ms_median"))}
    if isinstance(value, list):
        return [_timing_free(v) for v in value]
    return value


def _digest(value: Any) -> str:
    """SHA-256 (hex) of ``value`` as sorted-key JSON."""
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()


def figure_summary(figures: Mapping[str, Any]) -> dict[str, Any]:
    """Numbers read off the plotted data of each figure (for ``numbers.json``; SI units)."""
    import numpy as np

    out: dict[str, Any] = {}
    data = {k: f["data"] for k, f in figures.items()}
    if "fig7_barrier" in data:
        out["fig7_min_plotted_h_m"] = {n: float(np.min(v["h_m"]))
                                       for n, v in data["fig7_barrier"].items()
                                       if isinstance(v, Mapping)}
    if "fig10_tracking_error" in data:
        out["fig10_error_rms_max_m"] = {
            n: [float(np.sqrt(np.mean(np.square(v["error_m"])))), float(np.max(v["error_m"]))]
            for n, v in data["fig10_tracking_error"].items() if isinstance(v, Mapping)}
    if "fig8_mu_bounds" in data:
        out["fig8_mu_upper_peak"] = {n: float(np.max(v["mu_upper"]))
                                     for n, v in data["fig8_mu_bounds"].items()
                                     if isinstance(v, Mapping)}
    if "mc_histograms" in data:
        out["mc_rmse_mean_m"] = {n: float(np.mean(v["rmse_m"])) if len(v["rmse_m"]) else None
                                 for n, v in data["mc_histograms"].items()}
    return out


def numbers(rep: Reproduction) -> dict[str, Any]:
    """The deterministic numbers of a reproduction (same seeds -> same dict).

    The ledger without its CPU-time claims, the Monte Carlo rows as a digest, the mu curves as
    a digest; no wall or CPU time anywhere.
    """
    comp = rep.comparison
    ledger = [e for e in comp.get("ledger", []) if "CPU" not in e["claim"]
              and "computation" not in e["claim"]]
    designs = [{k: v for k, v in d.items() if k not in ("mu_upper", "mu_lower")}
               for d in rep.robustness.get("designs", [])]
    return _timing_free({
        "config": {k: v for k, v in rep.config.to_dict().items()
                   if k not in ("out", "workers", "progress")},
        "scenario": rep.scenario.to_dict(), "controllers": list(rep.controllers),
        "scenarios": rep.scenarios,
        "comparison": {k: comp.get(k) for k in ("single", "uncertainty_free", "robustness",
                                                "table_v", "definitions")} | {"ledger": ledger},
        "mc_rows_sha256": _digest(_timing_free(rep.mc_rows)), "mc_rows": len(rep.mc_rows),
        "robustness": designs,
        "robustness_curves_sha256": _digest([(d.get("mu_upper"), d.get("mu_lower"))
                                             for d in rep.robustness.get("designs", [])]),
        "run_metrics": rep.run_metrics, "figures": figure_summary(rep.figures),
        "videos": rep.videos,
        "matched": {k: v for k, v in rep.matched.items() if k not in ("code", "run_id")},
        "falsification": [{"controller": r["controller"], "worst": r["worst"]["objective"]}
                          for r in rep.falsification],
    })


def _rel(path: Path, out: Path) -> str:
    """``path`` relative to the report directory ``out``, with forward slashes."""
    return path.relative_to(out).as_posix()


def _command(rep: Reproduction) -> str:
    """The command line that makes this report."""
    cfg = rep.config
    return ("python -m testbed reproduce --out " + str(cfg.out) + f" --runs {cfg.runs}"
            f" --level {cfg.level:g} --block-runs {cfg.block_runs} --tracking-runs "
            f"{cfg.tracking_runs} --falsify-budget {cfg.falsify_budget}"
            + (" --quick" if cfg.quick else "") + f" --seed {cfg.seed} --fps "
            f"{cfg.video_fps:g} --size {cfg.video_size[0]}x{cfg.video_size[1]}")


def build_context(rep: Reproduction, total_s: float) -> dict[str, Any]:
    """Everything :func:`render_report` needs, as plain data (``total_s``: wall time [s])."""
    out = rep.config.out
    formulation = (ROOT / "docs" / "formulation.md")
    text = formulation.read_text() if formulation.is_file() else ""
    if text:
        (out / "formulation.md").write_text(text)
    figures = [{"name": n, "title": FIGURE_TITLES.get(n, n), "png": _rel(Path(f["png"]), out),
                "svg": _rel(Path(f["svg"]), out)} for n, f in rep.figures.items()]
    videos = [{"name": n, **v} for n, v in rep.videos.items()]
    cfg = rep.config
    return {
        "title": "DSA-mu in MuJoCo: the paper's study, reproduced",
        "generated_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "command": _command(rep),
        "config": cfg.to_dict(), "quick": cfg.quick, "runs": rep.comparison.get("runs", cfg.runs),
        "scenario_name": rep.scenario.name, "scenario": rep.scenario.to_dict(),
        "controllers": list(rep.controllers), "synthesized": rep.synthesized,
        "tables": all_tables(rep), "figures": figures, "videos": videos,
        "answer": matched_answer(rep.matched) if rep.matched else "",
        "formulation": {"headings": re.findall(r"^#{2,3} (.+)$", text, flags=re.M),
                        "text": text},
        "versions": dependency_versions(), "machine": machine(),
        "stages_s": dict(rep.stages_s), "total_s": total_s,
        "reference_note": None,
    }


def write_report(rep: Reproduction, total_s: float) -> dict[str, Any]:
    """Write ``report.json``, ``numbers.json``, ``reproduce.json``, ``index.html``, README.

    Parameters
    ----------
    rep : Reproduction
        What the reproduction produced; the report goes to ``rep.config.out``.
    total_s : float
        Wall time of the reproduction so far [s].

    Returns
    -------
    dict
        The context (also ``report.json``).

    """
    out = rep.config.out
    context = build_context(rep, total_s)
    (out / CONTEXT).write_text(json.dumps(context, indent=1) + "\n")
    (out / NUMBERS).write_text(json.dumps(numbers(rep), indent=1, sort_keys=True,
                                          default=jsonable) + "\n")
    manifest = {"config": context["config"], "stages_s": context["stages_s"],
                "versions": context["versions"], "machine": context["machine"],
                "videos": rep.videos, "figures": {f["name"]: f["png"] for f in
                                                  context["figures"]},
                "synthesized": rep.synthesized}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1, default=jsonable) + "\n")
    render_report(context, out)
    return context
