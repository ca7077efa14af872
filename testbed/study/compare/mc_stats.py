"""Table V statistics of one controller's Monte Carlo rows (failed runs counted, not averaged)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

#: Factors of the sensitivity table of the success rate.
SENSITIVITY_FACTORS: tuple[float, ...] = (1.5, 2.0, 3.0, 4.0)


def mc_stats(rows: Sequence[dict[str, Any]], threshold: float,
             safe_rmse: float, band: float) -> dict[str, Any]:
    """Table V statistics of one controller's Monte Carlo rows.

    A run *failed* when its row has a ``failure`` or ``diverged``; ``failed`` counts them
    (``diverged`` the diverged among them) and ``completed`` the others. Failed runs stay in
    the denominator of every rate (collision, safety violation, success) and add no metric:
    the counts ``collisions`` and ``safety_violations`` and the RMSE, clearance and min h
    statistics are over the completed runs. No rows: every rate and statistic is None.
    """
    done = [r for r in rows if r.get("failure") is None and not r.get("diverged")]

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in done if r.get(key) is not None], dtype=float)

    def ok(r: dict[str, Any], thr: float, strict_safety: bool) -> bool:
        fine = (r.get("failure") is None and not r.get("diverged") and r.get("rmse_m") is not None
                and not r.get("collision") and r["rmse_m"] < thr)
        return bool(fine and (not strict_safety or not r.get("safety_violation")))

    def stat(f: Callable[[np.ndarray], Any], values: np.ndarray, least: int = 1) -> Any:
        return float(f(values)) if values.size >= least else None

    def rate(count: float) -> float | None:
        return float(count) / n if n else None

    n = len(rows)
    collisions = sum(bool(r.get("collision")) for r in done)
    violations = sum(bool(r.get("safety_violation")) for r in done)
    rmse, clear, min_h = col("rmse_m"), col("min_clearance_m"), col("min_h_m")
    return {
        "runs": n, "completed": len(done), "failed": n - len(done),
        "diverged": sum(bool(r.get("diverged")) for r in rows),
        "collisions": collisions, "safety_violations": violations,
        "collision_rate": rate(collisions), "safety_violation_rate": rate(violations),
        "rmse_mean_m": stat(np.mean, rmse),
        "rmse_std_m": stat(lambda v: np.std(v, ddof=1), rmse, 2),
        "rmse_p2_5_m": stat(lambda v: np.percentile(v, 2.5), rmse),
        "rmse_p97_5_m": stat(lambda v: np.percentile(v, 97.5), rmse),
        "min_clearance_min_m": stat(np.min, clear), "min_clearance_mean_m": stat(np.mean, clear),
        "min_h_min_m": stat(np.min, min_h), "min_h_mean_m": stat(np.mean, min_h),
        "tv_u_mean": stat(np.mean, col("tv_u")),
        "campaign_cpu_ms_mean": stat(np.mean, col("cpu_ms_mean")),
        "success_rate": rate(sum(ok(r, threshold, True) for r in rows)),
        "success_rate_no_collision": rate(sum(ok(r, threshold, False) for r in rows)),
        "success_sensitivity": {
            f"{f:g}": rate(sum(ok(r, f * safe_rmse + band, True) for r in rows))
            for f in SENSITIVITY_FACTORS},
    }
