"""A run's time series as a table: CSV, Parquet or npz, the unit in every column's name.

``python -m testbed run --trajectory FILE`` writes one row per control step (1 ms) of the run's
log (:class:`testbed.runner.log.RunLog`); the file's suffix picks the format (``.csv``,
``.parquet``, ``.npz``: one array per column). The columns, the unit after the last ``_``:

- ``t_s``: time [s];
- ``q1_rad`` .. ``q3_rad``, ``qdot1_rad_s`` .. ``qdot3_rad_s``: the true joint state;
- ``q_measured1_rad`` ..: the joint angles the controller saw (sensor noise included);
- ``u1_rad_s`` .. (velocity level) or ``u1_nm`` .. (torque level): the command;
- ``tau1_nm`` ..: the applied actuator torque [N m];
- ``q_d1_rad`` ..: the reference in joint space; ``p_ref_x_m``, ``p_ref_y_m``: in the plane;
- ``p_e_x_m``, ``p_e_y_m``: the end-effector; ``error_m``: ||p_e - p_ref||;
- ``h_m``: the barrier at the true obstacle (h < 0: a violation); ``clearance_m``: the distance
  to the obstacle surface (< 0: a collision; :mod:`testbed.runner.safety`);
- each diagnostic the controller reports, as 0/1 (``safety_active``, ``mpc_qp``;
  :mod:`controllers.base`).

With pandas: ``pd.read_csv("run.csv")``, ``pd.read_parquet("run.parquet")`` or
``pd.DataFrame(dict(np.load("run.npz")))``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from testbed.errors import TestbedError
from testbed.runner.log import RunResult

#: The formats by file suffix.
FORMATS = (".csv", ".parquet", ".npz")


def trajectory_columns(result: RunResult) -> dict[str, np.ndarray]:
    """The run's columns (module docstring), each an array of one value per logged step."""
    log = result.log
    u_unit = "rad_s" if result.command_level == "velocity" else "nm"
    cols: dict[str, np.ndarray] = {"t_s": np.asarray(log.t)}
    for name, array, unit in (("q", log.q, "rad"), ("qdot", log.qdot, "rad_s"),
                              ("q_measured", log.q_measured, "rad"), ("u", log.u, u_unit),
                              ("tau", log.tau, "nm"), ("q_d", log.q_d, "rad")):
        for j in range(3):
            cols[f"{name}{j + 1}_{unit}"] = np.asarray(array)[:, j]
    for name, array in (("p_ref", log.p_ref), ("p_e", log.p_e)):
        cols[f"{name}_x_m"], cols[f"{name}_y_m"] = np.asarray(array)[:, 0], np.asarray(array)[:, 1]
    cols["error_m"] = np.linalg.norm(np.asarray(log.p_e) - log.p_ref, axis=-1)
    cols["h_m"], cols["clearance_m"] = np.asarray(log.h), np.asarray(log.clearance)
    for name in ("safety_active", "mpc_qp"):
        flags = getattr(log, name)
        if flags is not None:
            cols[name] = np.asarray(flags, dtype=np.int8)
    return cols


def trajectory_format(path: Path) -> str:
    """The format of ``path`` by its suffix; TestbedError for a suffix of none of them."""
    suffix = Path(path).suffix
    if suffix not in FORMATS:
        raise TestbedError(f"--trajectory FILE must end in {', '.join(FORMATS)}, got "
                           f"{str(path)!r}")
    return suffix


def write_trajectory(result: RunResult, path: Path) -> Path:
    """Write the run's time series to ``path`` (``.csv``, ``.parquet`` or ``.npz``).

    Raises
    ------
    TestbedError
        For another suffix, or a run that kept no log.

    """
    path = Path(path)
    trajectory_format(path)
    if len(result.log.t) == 0 and result.metrics.get("rmse_m") is not None:
        raise TestbedError("this run kept no per-step log (keep_logs=False): nothing to write")
    cols = trajectory_columns(result)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        np.savez(path, **cols)  # type: ignore[arg-type]
        return path
    import pandas as pd

    frame = pd.DataFrame(cols)
    if path.suffix == ".csv":
        frame.to_csv(path, index=False, float_format="%.17g")
    else:
        frame.to_parquet(path, index=False)
    return path
