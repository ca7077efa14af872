"""D-G-K on the torque-level arm (issue 14): the parametric mass model, its LFT and the designs.

Default suite: the affine model, the LFT's exactness, the mass error along the path and the
mixed plant's wiring (a few seconds each). ``-m slow``: both designs (complex-cover D-K and
D-G-K, several minutes on 2 shared cores), the gridding check of the mixed-mu bound and the
8 MuJoCo corners of ``paper_torque_free``.
"""

from __future__ import annotations

import functools
import itertools

import mujoco
import numpy as np
import pytest

from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.lft import lft_upper
from testbed.arm.model import LINKS
from testbed.design.torque import mixed as tm
from testbed.design.torque.plants import TorqueWeights, disturbance_bound, torque_tracking
from testbed.design.torque.synthesis import input_transform, prepare_torque
from testbed.design.uncertainty import barrier_linearization
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS

SCENARIO = SCENARIOS.get("paper_torque")


@functools.lru_cache(maxsize=1)
def _transform() -> np.ndarray:
    return input_transform(SCENARIO)


@functools.lru_cache(maxsize=1)
def _path() -> tuple[np.ndarray, np.ndarray]:
    return tm.path_mass_error(SCENARIO, _transform())


def _q0() -> np.ndarray:
    qs, sigma = _path()
    return qs[int(np.argmax(sigma))]


def _pm() -> tm.ParametricMass:
    return tm.parametric_mass(SCENARIO, _q0(), _transform())


def test_the_mass_matrix_is_affine_in_the_six_parameters_with_ranks_1_2_2_1_1_1() -> None:
    """M(q) = M_fixed + sum p_j A_j at random scales, and equal to the simulated plant's M."""
    rng = np.random.default_rng(0)
    pm = _pm()
    p0 = np.array([p.nominal for p in pm.params])
    for q in _path()[0][::30]:
        fixed, basis = tm.mass_basis(SCENARIO, q)
        for _ in range(3):
            scale = rng.uniform(0.6, 1.4, 6)
            m = tm.scaled_arm(SCENARIO, scale[:3], scale[3:]).mass_matrix(q)
            np.testing.assert_allclose(m, fixed + np.einsum("j,jkl->kl", scale * p0, basis),
                                       atol=1e-12)
    assert pm.ranks == (1, 2, 2, 1, 1, 1)  # link 1's centre of mass moves with joint 1 only
    assert pm.blk == [[-1, 0], [-2, 0], [-2, 0], [-1, 0], [-1, 0], [-1, 0]]
    realization = SCENARIO.realize(3)  # the simulated plant (scene model, sampled factors)
    model = make_plant(SCENARIO, realization, "torque")
    data = mujoco.MjData(model)
    data.qpos[:3] = pm.q
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    assert model.nv == 3 and all(model.body(n).mass[0] != 2.0 for n in LINKS)
    delta = np.concatenate([realization.mass_scale, realization.inertia_scale]) - 1.0
    np.testing.assert_allclose(full, pm.mass_matrix(delta / SCENARIO.uncertainty.spread),
                               atol=1e-12)


def test_the_lft_is_the_closed_form_at_the_64_corners_and_inside() -> None:
    """F_u(lft, diag(delta_j I_rj)) = T^-1 M(q0, delta)^-1 M0(q0) T to 1e-10."""
    pm = _pm()
    rng = np.random.default_rng(1)
    deltas = np.vstack([tm.corners(), rng.uniform(-1.0, 1.0, (20, 6))])
    t = pm.transform
    for delta in deltas:
        scale = 1.0 + SCENARIO.uncertainty.spread * delta
        m = tm.scaled_arm(SCENARIO, scale[:3], scale[3:]).mass_matrix(pm.q)
        closed = np.linalg.solve(t, np.linalg.solve(m, pm.m0 @ t))
        np.testing.assert_allclose(pm.sample(delta), closed, atol=1e-10)
        np.testing.assert_allclose(pm.exact(delta), closed, atol=1e-10)
    np.testing.assert_allclose(pm.sample(np.zeros(6)), np.eye(3), atol=1e-12)
    # the 8 corners of the scenarios (a link's mass and inertia scaled alike) are among them
    same = [np.r_[c, c] for c in itertools.product((-1.0, 1.0), repeat=3)]
    assert all(any(np.array_equal(s, d) for d in tm.corners()) for s in same)


def test_one_configuration_leaves_out_the_path() -> None:
    """q0 is the path's largest corner error (0.300); the barrier point's is 0.258."""
    sigma, pm = _path()[1], _pm()
    assert pm.corner_error() == pytest.approx(sigma.max(), rel=1e-12)
    barrier = tm.parametric_mass(SCENARIO, barrier_linearization(SCENARIO).q, _transform())
    assert 0.25 < sigma.min() < barrier.corner_error() < sigma.max() < 0.32


def test_the_mixed_plant_is_torque_tracking_with_the_parametric_input() -> None:
    """At delta = 0 the mixed plant is the cover's with W_I = 0; at a corner u -> e is -G (I+E)."""
    ctx, transform, residual = prepare_torque(SCENARIO)
    pm = tm.parametric_mass(SCENARIO, _q0(), transform)
    w, d_gain = TorqueWeights(), disturbance_bound(SCENARIO, transform)
    gp = tm.mixed_tracking(ctx.plant, pm, w, d_gain, residual.bound)
    base = torque_tracking(ctx.plant, ctx.cover_weight, w, d_gain, residual.bound)
    nr = sum(pm.ranks)
    assert gp.blk[6:] == base.blk[1:] and gp.P.ninputs == base.P.ninputs - 3 + nr
    omega = np.array([0.3, 3.0, 30.0, 300.0])
    nominal = lft_upper(gp.P, np.zeros((nr, nr)))
    cover = lft_upper(base.P, np.zeros((3, 3)))
    np.testing.assert_allclose(freqresp_batch(nominal, omega),
                               freqresp_batch(cover, omega), atol=1e-9)
    delta = np.array([1.0, -1.0, 1.0, 1.0, -1.0, -1.0])
    at = lft_upper(gp.P, np.diag(np.repeat(delta, pm.ranks)))
    g = freqresp_batch(ctx.plant, omega)
    u_to_e = freqresp_batch(at, omega)[:, -6:-3, -3:]
    np.testing.assert_allclose(u_to_e, -g @ pm.exact(delta), atol=1e-9)


def test_zero_masses_set_a_floor_of_0_2_on_the_mixed_mu() -> None:
    """At delta = -5 every parameter is 0 and M = M_fixed = 0: mu(D11) = 1/5 at omega = inf.

    The plant and K vanish there, so every controller's mixed mu on this structure is >= 0.2;
    a grid ending at 1e5 rad/s can report less (the cover design: 0.1976).
    """
    pm = _pm()
    np.testing.assert_allclose(pm.mass_matrix(-5.0 * np.ones(6)), 0.0, atol=1e-12)
    nr = sum(pm.ranks)
    d11 = np.asarray(pm.lft.m.D)[:nr, :nr]
    bounds = mussv(d11.astype(complex), pm.blk, scalings="split")
    assert bounds.peak == pytest.approx(0.2, rel=1e-3)


@pytest.fixture(scope="module")
def pair() -> tm.MixedDesigns:
    return tm.design_pair(SCENARIO)


@pytest.mark.slow
def test_dgk_lowers_the_mixed_mu_of_the_complex_cover_design(pair: tm.MixedDesigns) -> None:
    """The issue's claim: on the parametric structure dgk's certified mu <= the cover design's.

    D-G-K starts from the cover design (its first iterate), so the best iterate is never worse;
    both sit at the structure's floor 0.2 (w = inf, zero masses at delta = -5).
    """
    print(pair.mixed_mu, pair.seconds, {k: d.K.nstates for k, d in pair.designs.items()})
    assert 0.2 - 1e-6 <= pair.mixed_mu["mu_dgk"] <= pair.mixed_mu["mu"] + 1e-9 < 1.0


@pytest.mark.slow
def test_the_gridded_corners_lie_under_the_mixed_mu_bound(pair: tm.MixedDesigns) -> None:
    """mu <= beta < 1: at every corner of radius 1/beta the loop is stable and its gain <= beta.

    (Main loop theorem, Delta_k = 0: any real delta with |delta_j| <= 1/beta keeps the loop
    stable and the performance channels' sigma_max at most beta, on the grid mu was computed on.)
    """
    design = pair.designs["mu_dgk"]
    beta = pair.mixed_mu["mu_dgk"]
    radius = 0.99 / beta  # inside the bound: at 1/beta = 5 the corner delta = -5 has no mass
    stable, gain = tm.corner_gains(design.closed_loop, pair.mass.ranks, radius, design.omega)
    print(f"beta {beta:.4f}: corner gains {gain.min():.4f}..{gain.max():.4f}")
    assert stable.all() and gain.max() <= beta * (1 + 1e-6)  # robust performance at mu <= beta
    stable, gain = tm.corner_gains(design.closed_loop, pair.mass.ranks, 1.0, design.omega)
    assert stable.all() and gain.max() <= beta  # the scenarios' corners: 0.138


@pytest.mark.slow
def test_both_designs_track_at_the_8_corners_in_mujoco(pair: tm.MixedDesigns) -> None:
    """paper_torque_free, seed 0: the 8 mass-and-inertia corners, RMSE [mm] of both."""
    free = SCENARIOS.get("paper_torque_free")
    rmse = {k: tm.corner_rmse(d.spec, free) for k, d in pair.designs.items()}
    print({k: np.round(1e3 * v, 4).tolist() for k, v in rmse.items()})
    for v in rmse.values():  # measured worst: mu 0.331 mm, mu_dgk 1.313 mm
        assert np.all(np.isfinite(v)) and v.max() < 2e-3
