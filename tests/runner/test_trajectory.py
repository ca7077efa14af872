"""``run --trajectory FILE``: the run's time series as CSV, Parquet or npz, units in the names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import shortened
from controllers.registry import make_controller
from testbed.cli import main
from testbed.runner import simulate
from testbed.runner.trajectory import trajectory_columns

SHORT = ["--scenario", "paper", "--set", "duration=0.2"]
UNITS = ("_s", "_rad", "_rad_s", "_nm", "_m")


def _load(path: Path) -> pd.DataFrame:
    if path.suffix == ".csv":
        return pd.read_csv(path)
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    return pd.DataFrame(dict(np.load(path)))


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".npz"])
def test_the_time_series_is_the_runs_log(tmp_path: Path, suffix: str, capsys) -> None:
    path = tmp_path / f"run{suffix}"
    assert main(["run", *SHORT, "--controllers", "mu_cbf", "--trajectory", str(path)]) == 0
    assert f"trajectory: {path}" in capsys.readouterr().out
    frame = _load(path)
    log = simulate(shortened("paper", 0.2), make_controller("mu_cbf"), 0).log
    assert len(frame) == len(log.t) == 200
    np.testing.assert_array_equal(frame["t_s"], log.t)
    np.testing.assert_array_equal(frame[["q1_rad", "q2_rad", "q3_rad"]], log.q)
    np.testing.assert_array_equal(frame[["u1_rad_s", "u2_rad_s", "u3_rad_s"]], log.u)
    np.testing.assert_array_equal(frame[["p_ref_x_m", "p_ref_y_m"]], log.p_ref)
    np.testing.assert_array_equal(frame["h_m"], log.h)
    np.testing.assert_allclose(frame["error_m"], np.linalg.norm(log.p_e - log.p_ref, axis=1))
    assert frame["safety_active"].isin([0, 1]).all()  # the filter's own diagnostic
    assert all(c.endswith(UNITS) for c in frame.columns if c not in ("safety_active",
                                                                     "mpc_qp")), frame.columns


def test_a_torque_level_command_is_in_newton_metres() -> None:
    result = simulate(shortened("nominal", 0.05), make_controller("ctc"), 0)
    cols = trajectory_columns(result)
    assert "u1_nm" in cols and "u1_rad_s" not in cols and "tau3_nm" in cols


def test_a_bad_suffix_is_refused_before_the_run(tmp_path: Path, capsys) -> None:
    assert main(["run", *SHORT, "--controllers", "pd", "--trajectory",
                 str(tmp_path / "run.xlsx")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: --trajectory FILE must end in .csv, .parquet, .npz, got "
                   f"'{tmp_path / 'run.xlsx'}'")
    assert main(["run", *SHORT, "--controllers", "pd,ctc", "--trajectory",
                 str(tmp_path / "run.csv")]) == 2
    assert "--trajectory needs exactly one controller" in capsys.readouterr().err
