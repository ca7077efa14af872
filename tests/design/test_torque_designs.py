"""The stored torque-level designs of `paper_torque` (issue 12): cover, certificates, MuJoCo.

``python -m testbed synthesize --regime paper_torque`` stores ``hinf``, ``mu`` and ``dsa_mu``
under ``controllers/synthesized/paper_torque/`` (testbed/design/torque/synthesis.py).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from conftest import paper_corner, rebuilt_mu_peak
from controllers.knobs import margin_of
from controllers.lti.inverse_dynamics import InverseDynamics
from controllers.regime_store import design_regime
from controllers.registry import make_controller
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.torque.plants import FEEDBACK_MARGIN, MASS_COVER_FROM
from testbed.design.torque.synthesis import (
    identify_acceleration_plant,
    input_transform,
    torque_cover,
)
from testbed.errors import ControllerError
from testbed.runner import simulate
from testbed.runner.regime import check_regimes
from testbed.scenarios import SCENARIOS

DESIGNS = ("hinf", "mu", "dsa_mu", "dsa_mu_task")
#: The stored designs are package data: a missing file fails every test here, naming it.
pytestmark = pytest.mark.shipped(*(f"paper_torque/{name}{suffix}" for name in DESIGNS
                                   for suffix in (".npz", ".json", ".plant.npz")))
MASS_CORNERS = ((1.2, 1.2, 1.2), (0.8, 0.8, 0.8), (1.2, 1.2, 0.8), (0.8, 0.8, 1.2))


@functools.cache
def _cover():  # type: ignore[no-untyped-def]
    scenario = SCENARIOS.get("paper_torque")
    transform = input_transform(scenario)
    accel = identify_acceleration_plant(scenario)
    import control as ct

    plant_d = ct.ss(accel.A, accel.B @ transform, accel.C, accel.D, accel.dt)
    return torque_cover(scenario, plant_d, transform), plant_d


@pytest.mark.parametrize("name", DESIGNS)
def test_a_stored_torque_design_runs_through_the_inverse_dynamics(name: str) -> None:
    """``paper_torque/NAME`` is the acceleration design behind tau = M0 (qddot_d + T u) + c0.

    (Before this test the registry built it as a bare LTIController whose u went out as a
    torque: TV(u) 3.8e5 N m on `paper_torque_free` instead of 2030.)
    """
    controller = make_controller(f"paper_torque/{name}")
    assert isinstance(controller, InverseDynamics)
    assert design_regime(controller) == "paper_torque"
    assert controller.spec.inputs[:2] == ("tracking_error", "velocity_error")
    with pytest.raises(ControllerError, match="designed for regime 'paper_torque'"):
        check_regimes(SCENARIOS.get("paper"), {name: controller})
    if name.startswith("dsa_mu"):  # the safety knob reaches the LTI part: NAME@M
        moved = make_controller(f"paper_torque/{name}@0.04")
        assert isinstance(moved, InverseDynamics) and margin_of(moved) == 0.04
        assert design_regime(moved) == "paper_torque"


@pytest.mark.parametrize("name", ["mu", "dsa_mu", "dsa_mu_task"])
def test_the_torque_certificates_hold_on_the_rebuilt_closed_loop(name: str) -> None:
    """N = F_l(P, K) from the stored P and K, mussv on the grid: the peak is below 1."""
    peak, _, _ = rebuilt_mu_peak(f"paper_torque/{name}")
    recorded = make_controller(f"paper_torque/{name}").spec.metadata["synthesis"]["mu_peak"]
    assert peak < 1.0
    assert peak == pytest.approx(recorded, rel=1e-4)  # the same bound, the same grid: 3e-11


def test_the_two_part_cover_covers_every_linearization() -> None:
    """Above the split |G_0^-1 G_i - I| <= |W_I|; below it each member is G_0 (I + E_i)
    (I - Delta_k,i G_0 (I + E_i))^-1-exactly, with |E_i| <= |W_I| and the bound on Delta_k.
    """
    covered, _ = _cover()
    fam, res = covered.family, covered.residual
    w_i = np.abs(freqresp_batch(covered.cover.weight, fam.omega)[:, 0, 0])
    split = len(res.omega)
    assert fam.omega[split] >= MASS_COVER_FROM > fam.omega[split - 1]
    assert np.all(fam.rel_error[:, split:] <= w_i[split:] * (1 + 1e-6))
    e = np.linalg.solve(fam.nominal[split][None], fam.responses[:, split]) - np.eye(3)
    assert np.linalg.norm(e, 2, axis=(1, 2)).max() <= w_i[split] * (1 + 1e-6)
    for i in range(len(fam.responses)):
        for f in range(split):
            g0, gi = fam.nominal[f], fam.responses[i, f]
            delta = np.linalg.solve(np.eye(3) + e[i], np.linalg.inv(g0)) - np.linalg.inv(gi)
            rebuilt = np.linalg.solve(np.eye(3) - g0 @ (np.eye(3) + e[i]) @ delta,
                                      g0 @ (np.eye(3) + e[i]))
            np.testing.assert_allclose(rebuilt, gi, rtol=1e-8, atol=1e-12)
            inner = np.linalg.norm((np.eye(3) + e[i]) @ delta, 2)
            assert inner <= res.bound / FEEDBACK_MARGIN * (1 + 1e-9)
    # the reason for two parts: one multiplicative cover is near 1 where the stiffness acts
    assert fam.rel_error[:, : split // 3].max() > 0.5 > w_i[split:].max()


def test_torque_mu_answers_the_disturbance_that_ctc_does_not() -> None:
    """`paper_torque_free`, seed 0: mu 0.33 mm, ctc 7.57 mm (the Sec. V disturbance's).

    W_d carries the disturbance at its size in u units (30) and the loop measures e_dot; the
    effort weight rising from 100 rad/s keeps TV(u) at ctc's level (2030 against 2177 N m).
    """
    free = SCENARIOS.get("paper_torque_free")
    mu = simulate(free, make_controller("paper_torque/mu"), 0)
    ctc = simulate(free, make_controller("ctc"), 0)
    assert not mu.diverged and mu.metrics["rmse_m"] < 0.1 * ctc.metrics["rmse_m"]
    assert mu.metrics["tv_u"] < 1.5 * ctc.metrics["tv_u"]


def test_the_masses_barely_move_the_robust_torque_design() -> None:
    """The issue's "uncertainty matters" test, answered by the physics: it does not, here.

    `paper_torque_free`, seed 0, the +20 % corner against nominal: mu +0.50 % (0.3296 ->
    0.3312 mm), ctc +0.46 %. The error is the disturbance's, and the 20 % inertial torque error
    (0.2 x 0.87 N m) is 30 times smaller; mu's loop gain makes it smaller still.
    """
    free = SCENARIOS.get("paper_torque_free")
    rmse = [simulate(dataclasses.replace(free, name="corner", uncertainty=u),
                     make_controller("paper_torque/mu"), 0).metrics["rmse_m"]
            for u in (dataclasses.replace(free.uncertainty, mode="none"),
                      dataclasses.replace(free.uncertainty, mode="fixed", mass_scale=(1.2,) * 3,
                                          inertia_scale=(1.2,) * 3))]
    change = (rmse[1] - rmse[0]) / rmse[0]
    assert 0.0 < change < 0.05


@pytest.mark.parametrize(("name", "rmse_mm"), [("dsa_mu", 17.1), ("dsa_mu_task", 12.1)])
def test_torque_dsa_mu_keeps_min_h_at_the_four_mass_corners(name: str, rmse_mm: float) -> None:
    """Measured (seed 0, 7 s): dsa_mu min h +1.21 mm at every corner, RMSE 17.07-17.09 mm;
    dsa_mu_task (task-space W_p, h_act 35 mm) +1.42 mm, RMSE 12.02-12.09 mm (ctc_hocbf:
    21.3 mm, mpc_torque 20.2 mm at d_m = 1 cm, min h +10 mm)."""
    torque = SCENARIOS.get("paper_torque")
    for corner in MASS_CORNERS:
        scenario = dataclasses.replace(paper_corner(corner), name="corner",
                                       actuation=torque.actuation, obstacle=torque.obstacle)
        run = simulate(scenario, make_controller(f"paper_torque/{name}"), 0)
        assert not run.diverged and run.metrics["min_h_m"] >= 0.0, (corner, run.metrics)
        assert run.metrics["rmse_m"] == pytest.approx(rmse_mm * 1e-3, rel=0.02)
