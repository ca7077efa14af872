"""Regime covers and the torque-level identification (issue 12, slices 3 and 5)."""

from __future__ import annotations

import json

import control as ct
import numpy as np

from controllers.registry import SYNTHESIZED_DIR
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.identify import linearize_outer_loop
from testbed.design.regimes import REGIME_MANIFEST, hold_below
from testbed.design.torque.identify import identify_torque_plant
from testbed.design.uncertainty import COVER_GRID, PlantFamily, plant_family
from testbed.scenarios import SCENARIOS


def test_hold_below_keeps_each_member_s_relative_error_below_the_grid() -> None:
    g0 = ct.ss(-np.eye(3), np.eye(3), np.eye(3), np.zeros((3, 3)))
    omega = np.array([0.1, 1.0])
    e = np.diag([0.1, -0.2, 0.3])
    resp = np.einsum("fij,jl->fil", freqresp_batch(g0, omega), np.eye(3) + e)[None]
    fam = PlantFamily(omega=omega, responses=resp, nominal=freqresp_batch(g0, omega),
                      rel_error=np.zeros((1, 2)), labels=["x"])
    w, nominal, members = hold_below(fam, g0, np.array([1e-3, 1e-2]))
    np.testing.assert_allclose(w, [1e-3, 1e-2, 0.1, 1.0])
    rel = np.linalg.solve(nominal[None], members) - np.eye(3)
    np.testing.assert_allclose(rel[0, :2], [e, e], atol=1e-12)


def test_the_soft_regime_s_cover_covers_every_linearization_on_the_grid() -> None:
    """|W_I(jw)| >= sigma_max(G0^-1 (G_i - G0)) for every corner and sample, every w."""
    cover = json.loads((SYNTHESIZED_DIR / "paper_soft" / REGIME_MANIFEST).read_text())["cover"]
    w_i = np.abs(np.polyval(cover["num"], 1j * COVER_GRID)
                 / np.polyval(cover["den"], 1j * COVER_GRID))
    from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model

    g0 = load_prediction_model(SYNTHESIZED_DIR / "paper_soft" / PREDICTION_MODEL_FILE)
    family = plant_family(g0, SCENARIOS.get("paper_soft"), COVER_GRID)
    assert family.rel_error.shape == (72, len(COVER_GRID))
    assert np.all(family.rel_error <= w_i[None] * (1 + 1e-6))
    assert family.rel_error[:, 0].max() > 0.5  # kv x 0.03: the masses act at low frequency


def test_torque_identification_against_mujoco_linearization() -> None:
    """N4SID tau -> q vs mjd_transitionFD at t = 2.5 s: < 25 % on 2-300 rad/s, < 6 % above 30.

    Below 2 rad/s the one-point linearization and the model identified over 1-4 s part: the
    Coulomb friction of the path and the configuration's drift over the window (measured 146 %
    at 0.1 rad/s), so the bound is stated where the designs act.
    """
    scenario = SCENARIOS.get("paper_torque")
    g = identify_torque_plant(scenario)
    assert np.max(np.abs(np.linalg.eigvals(g.A))) <= 1.0 + 1e-12
    omega = np.logspace(np.log10(2.0), np.log10(300.0), 20)
    one = np.ones(3)
    lin = linearize_outer_loop(scenario, 2.5, mass_scale=one, inertia_scale=one)
    ident, lin_w = freqresp_batch(g, omega), freqresp_batch(lin, omega)
    rel = np.linalg.norm(ident - lin_w, 2, axis=(1, 2)) / np.linalg.norm(lin_w, 2, axis=(1, 2))
    assert rel.max() < 0.25, np.round(rel, 3)  # measured 0.20 at 2 rad/s
    assert rel[omega > 30].max() < 0.06, np.round(rel, 3)  # measured 0.049-0.054
