"""The robustness files: ``robustness.json``, ``robustness.md`` and ``mu_bounds.png`` / ``.svg``.

:func:`analyze` computes every stored design's robustness
(:func:`testbed.design.analysis.robustness`) and writes it with its table
(:mod:`testbed.study.robustness.tables`) and its plot (:mod:`testbed.study.robustness.figure`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from controllers.registry import SYNTHESIZED_DIR
from testbed.design.analysis import robustness
from testbed.design.velocity.designs import DESIGNS
from testbed.study.robustness.figure import mu_bounds_figure
from testbed.study.robustness.tables import markdown

#: Files written into the output folder.
ROBUSTNESS_JSON, ROBUSTNESS_MD, MU_BOUNDS_PNG = "robustness.json", "robustness.md", "mu_bounds.png"


def analyze(out_dir: str | Path, names: tuple[str, ...] = DESIGNS,
            directory: Path = SYNTHESIZED_DIR, measure: bool = True) -> dict[str, Any]:
    """Write ``robustness.md``, ``robustness.json`` and ``mu_bounds.png`` under ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        The output folder (made if missing).
    names : tuple of str
        Stored designs to analyse.
    directory : Path
        Where the designs are stored.
    measure : bool
        Also simulate each design on ``paper``, seed 0, for the measured min h [m], and give
        the safety-aware designs' certificates (LTI and time-varying; about 30 s).

    Returns
    -------
    dict
        The data of ``robustness.json`` (:func:`testbed.design.analysis.robustness`).

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = robustness(names, directory, measure, certify=measure)
    (out / ROBUSTNESS_JSON).write_text(json.dumps(result, indent=1) + "\n")
    (out / ROBUSTNESS_MD).write_text(markdown(result["designs"], result["obstacle_arc_s"]))
    mu_bounds_figure(result["designs"], result["omega"], out / MU_BOUNDS_PNG)
    return result
