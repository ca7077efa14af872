"""What a stored design's sidecar records of its synthesis: the D-K run and the cover.

Shared by the velocity designs (:mod:`testbed.design.velocity.designs`) and the torque-level ones
(:mod:`testbed.design.torque.designs`), so both sidecars carry the same keys.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import control as ct
import numpy as np

from controllers.robust import MusynResult
from controllers.robust.structure.ucover import UcoverResult


def dk_record(result: MusynResult) -> dict[str, Any]:
    """``gamma``, ``mu_peak``, ``mu_lower_peak``, ``best_iteration`` and ``history`` of D-K."""
    return {"gamma": result.gamma, "mu_peak": result.mu_peak,
            "mu_lower_peak": float(np.max(result.bounds.lower)),
            "best_iteration": result.best_iteration,
            "history": [dataclasses.asdict(it) for it in result.history]}


def cover_record(cover: UcoverResult) -> dict[str, Any]:
    """W_I as transfer-function coefficients, with the fit's order and side."""
    weight = ct.ss2tf(cover.weight)
    return {"num": weight.num[0][0].tolist(), "den": weight.den[0][0].tolist(),
            "order": cover.order, "side": cover.side}
