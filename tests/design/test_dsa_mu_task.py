"""The stored ``dsa_mu_task``: safe at the mass corners, safety response along J^+ n, no slow
modes, and its certificate recomputed from the stored plant (docs/formulation.md, "dsa_mu_task").

Each check is run on ``dsa_mu`` too where that shows it can fail: ``dsa_mu``'s steady safety
response points along grad h (cosine 0.45 with J^+ n) and it has modes at 0.066 rad/s.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from conftest import paper_corner, rebuilt_mu_peak
from controllers.lti.spec import LTISpec, load_lti
from controllers.registry import SYNTHESIZED_DIR, make_controller
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.analysis import safety_margin_prediction
from testbed.design.uncertainty import barrier_linearization
from testbed.design.velocity.certificate import activation_margin, assess, obstacle_arc_s
from testbed.design.velocity.designs import prepare
from testbed.runner import simulate
from testbed.scenarios import SCENARIOS

NAME = "dsa_mu_task"
#: The four mass corners of `paper`: every link's mass factor m and inertia factor i.
CORNERS = [((m,) * 3, (i,) * 3) for m in (0.8, 1.2) for i in (0.8, 1.2)]


def _spec(name: str = NAME) -> LTISpec:
    return load_lti(SYNTHESIZED_DIR / f"{name}.npz")


def _meta(name: str = NAME) -> dict:
    return _spec(name).metadata["synthesis"]


@pytest.mark.parametrize("mass,inertia", CORNERS)
def test_safe_at_the_mass_corners(mass, inertia) -> None:
    metrics = simulate(paper_corner(mass, inertia, duration_s=3.0), make_controller(NAME),
                       seed=0).metrics
    assert not metrics["diverged"]
    assert metrics["min_h_m"] >= 0.0, (mass, inertia, metrics["min_h_m"])


def _steady_response(spec: LTISpec) -> tuple[float, float]:
    """alpha and cos(q_ss, J^+ n) of a constant demand at q_0, from the stored K(z = 1).

    At DC the plant is an integrator, so the tracking loop passes M = K_e(1)^-1 K_s(1) and the
    activated safety loop settles at q = (I + M n_q g^T)^-1 M n_q sigma.
    """
    k_dc = spec.C @ np.linalg.solve(np.eye(spec.order) - spec.A, spec.B) + spec.D
    m = np.linalg.solve(k_dc[:, :3], k_dc[:, 3:])
    bar = barrier_linearization(SCENARIOS.get("paper"))
    g, n_q = bar.gradient, bar.direction
    q_ss = np.linalg.solve(np.eye(3) + np.outer(m @ n_q, g), m @ n_q)
    a = g @ m @ n_q
    return float(a / (1 + a)), float(q_ss @ n_q / np.linalg.norm(q_ss) / np.linalg.norm(n_q))


def test_steady_safety_response_is_along_pinv_normal() -> None:
    alpha, cosine = _steady_response(_spec())
    assert cosine > 0.9, cosine
    assert _steady_response(_spec("dsa_mu"))[1] < 0.9  # the joint-space metric's lag
    meta = _meta()
    assert alpha == pytest.approx(meta["alpha_dc"], rel=1e-3)
    assert alpha > 0.85


def test_activation_margin_follows_the_worst_case_rule() -> None:
    """h_act = 3.3 sigma + (1 - alpha) depth / alpha, alpha = min(alpha_dc, alpha_arc).

    sigma is the belief error of `paper`; alpha_arc agrees with the margin prediction of
    ``testbed.design.analysis`` (which takes the plant as q' = u) within 5 %.
    """
    meta, spec = _meta(), _spec()
    obstacle = SCENARIOS.get("paper").obstacle
    belief = meta["activation"]["belief_quantile"] * obstacle.belief_error_std_m
    assert meta["activation"]["belief_quantile"] == pytest.approx(3.3)
    prediction = safety_margin_prediction(NAME, obstacle.intrusion_m, obstacle_arc_s(
        SCENARIOS.get("paper")))
    assert prediction is not None
    assert meta["alpha_dc"] == pytest.approx(prediction["alpha_dc"], rel=1e-3)
    assert meta["alpha_arc"] == pytest.approx(prediction["alpha_arc"], rel=0.05)
    alpha = min(meta["alpha_dc"], meta["alpha_arc"])
    h_act = activation_margin(alpha, obstacle.intrusion_m, belief)
    assert spec.input_params["safety_signal"]["activation_m"] == pytest.approx(h_act)
    assert meta["activation_m"] == pytest.approx(h_act)


def _slowest_mode(spec: LTISpec) -> float:
    """Smallest |s| of the stored discrete controller's modes, s the inverse Tustin map [rad/s]."""
    z = np.linalg.eigvals(spec.A)
    s = 2.0 / spec.dt * (z - 1.0) / (z + 1.0)
    assert np.all(s.real < 0)
    return float(np.min(np.abs(s)))


def test_no_controller_mode_slower_than_the_bound() -> None:
    bound = _meta()["slow_pole_bound_rad_s"]
    assert bound >= 0.9
    assert _slowest_mode(_spec()) >= bound
    assert _slowest_mode(_spec("dsa_mu")) < bound


def test_certificate_from_the_stored_plant() -> None:
    """mu of F_l(P, K) on the stored grid, and W_J against the loop error measured afresh.

    The sidecar's ``certified`` must be exactly: mu < 1 on the stored grid and the measured
    loop error e_J(w) within |W_J(jw)| at every grid frequency; and both hold.
    """
    meta = _meta()
    peak, stored, omega = rebuilt_mu_peak(NAME)
    assert peak == pytest.approx(meta["mu_peak"], rel=1e-4)  # the same bound on the same grid
    ctx = prepare()
    assert ctx.plant_hash == _spec().metadata["plant_hash"]
    cover = meta["jacobian_cover"]
    w_j = ct.tf(cover["num"], cover["den"])
    fresh = assess(stored["K"], ctx.plant, ctx.scenario, ctx.barrier, w_j, omega,
                   meta["activation"]["belief_quantile"])
    need = np.asarray(fresh["jacobian_cover"]["measured"])
    weight = np.abs(freqresp_batch(ct.ss(w_j), np.asarray(cover["omega"]))[:, 0, 0])
    assert np.allclose(need, cover["measured"], rtol=1e-6)
    covered = bool(np.all(need <= weight))
    assert meta["certified"] == (peak < 1.0 and covered)
    # and it is certified (README, docs/formulation.md): both halves hold afresh
    assert peak < 1.0, peak
    assert covered, np.max(need / weight)
