"""Safety-margin and RMSE regression checks of the Sec. V controllers in MuJoCo.

Mass corners on `paper`: `dsa_mu` keeps min h >= 0 and `mu` violates at the four corners in
`tests/design/test_designs.py::test_dsa_mu_safe_and_mu_violates_at_mass_corners` (full 7 s runs);
`mu_cbf` (and `pd_cbf`) keep min h >= 0 at the corners in
``tests/controllers/safety/cbf/test_cbf.py` (the mass-corner test of `mu_cbf`).
This file adds `ctc` at the same corners, so the four controllers of the issue are all covered.

The regression bounds hold the values measured on this testbed (seed 0, full 7 s runs,
stored designs as of commit d865e95), with a stated tolerance: RMSE within
[measured / 1.25 - 0.1 mm, measured * 1.25 + 0.1 mm], min h above measured - 3 mm (and >= 0 for
the safe controllers). Two-sided on purpose: a safe controller whose RMSE collapses to sub-mm
stopped avoiding the obstacle. They guard against regressions and are not tuned to the paper's
numbers (which differ; see docs/comparison.md). After a deliberate change, re-measure with
``python -m testbed run --scenario S --controller all`` and update the table.
"""

from __future__ import annotations

import pytest

from conftest import paper_corner, shipped
from controllers.mpc.store import PREDICTION_MODEL_FILE
from controllers.registry import controller_names, make_controller
from testbed.runner import simulate
from testbed.scenarios import SCENARIOS

#: Same corners as tests/design/test_designs.py (per-link mass = inertia factor).
CORNERS = [(0.8, 0.8, 0.8), (1.2, 1.2, 1.2), (0.8, 1.2, 0.8), (1.2, 0.8, 1.2)]
#: RMSE tolerance: factor and absolute term [m].
RMSE_FACTOR, RMSE_ABS_M = 1.25, 1e-4
#: min h tolerance [m].
MIN_H_TOL_M = 3e-3

#: Measured RMSE [m], seed 0, 7 s: {controller: (nominal, paper)}.
MEASURED_RMSE_M: dict[str, tuple[float, float]] = {
    "pd": (0.029e-3, 0.134e-3),
    "ctc": (0.146e-3, 7.568e-3),
    "mpc": (17.823e-3, 20.309e-3),
    "pd_cbf": (17.919e-3, 20.446e-3),
    "mu_cbf": (21.234e-3, 24.289e-3),
    "hinf": (0.044e-3, 0.197e-3),
    "mu": (0.018e-3, 0.117e-3),
    "dsa_mu": (21.633e-3, 23.813e-3),
    "dsa_mu_literal": (0.117e-3, 0.541e-3),
}
#: Measured min h [m], seed 0, 7 s, of the controllers that keep h >= 0: (nominal, paper).
MEASURED_MIN_H_M: dict[str, tuple[float, float]] = {
    "mpc": (0.0100, 0.0104),
    "pd_cbf": (0.0100, 0.0107),
    "mu_cbf": (0.0100, 0.0086),
    "dsa_mu": (0.0136, 0.0183),
}
#: Controllers without a safety mechanism: the reference enters the ring by 3 cm on `paper`.
UNSAFE = ("pd", "ctc", "hinf", "mu", "dsa_mu_literal")
SCENARIO_INDEX = {"nominal": 0, "paper": 1}


#: The stored file each controller runs on (package data: missing, its tests fail).
STORED_FILE = {"mpc": PREDICTION_MODEL_FILE, "mu_cbf": "mu.npz", "hinf": "hinf.npz",
               "mu": "mu.npz", "dsa_mu": "dsa_mu.npz", "dsa_mu_literal": "dsa_mu_literal.npz"}


def _require(name: str) -> None:
    """Fail (never skip) when ``name`` is not registered or its shipped design is missing."""
    if name in STORED_FILE:
        shipped(STORED_FILE[name])
    assert name in controller_names(), f"{name!r} is not a registered controller"


_CASES = [(n, s) for n in MEASURED_RMSE_M for s in SCENARIO_INDEX]


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], dict]:
    """Every (controller, scenario) run once for the module (about 8 s)."""
    return {}


def _metrics(runs: dict, name: str, scenario: str) -> dict:
    if (name, scenario) not in runs:
        runs[name, scenario] = simulate(SCENARIOS.get(scenario), make_controller(name), 0).metrics
    return runs[name, scenario]


@pytest.mark.parametrize("name,scenario", _CASES)
def test_rmse_within_regression_bounds(runs, name: str, scenario: str) -> None:
    _require(name)
    measured = MEASURED_RMSE_M[name][SCENARIO_INDEX[scenario]]
    m = _metrics(runs, name, scenario)
    assert not m["diverged"]
    lo, hi = measured / RMSE_FACTOR - RMSE_ABS_M, measured * RMSE_FACTOR + RMSE_ABS_M
    assert lo <= m["rmse_m"] <= hi, (name, scenario, m["rmse_m"], (lo, hi))


@pytest.mark.parametrize("name,scenario", [(n, s) for n in MEASURED_MIN_H_M
                                           for s in SCENARIO_INDEX])
def test_safe_controllers_keep_their_margin(runs, name: str, scenario: str) -> None:
    _require(name)
    measured = MEASURED_MIN_H_M[name][SCENARIO_INDEX[scenario]]
    m = _metrics(runs, name, scenario)
    assert m["min_h_m"] >= 0.0 and not m["safety_violation"] and not m["collision"]
    assert m["min_h_m"] >= measured - MIN_H_TOL_M, (name, scenario, m["min_h_m"])


@pytest.mark.parametrize("name", UNSAFE)
def test_controllers_without_safety_violate_on_paper(runs, name: str) -> None:
    _require(name)
    m = _metrics(runs, name, "paper")
    assert m["safety_violation"] and m["min_h_m"] < -0.02  # the path is 3 cm inside
    assert not m["collision"]  # but never inside the obstacle itself (h > -d_s)


@pytest.mark.parametrize("corner", CORNERS)
def test_ctc_violates_at_mass_corners(corner) -> None:
    m = simulate(paper_corner(corner, duration_s=3.0), make_controller("ctc"), seed=0).metrics
    assert not m["diverged"]
    assert m["min_h_m"] < 0.0 and m["safety_violation"]
