"""Verified H-inf synthesis against an independent Riccati (DGKF) bisection.

The plants are normalized (D11 = 0, D12 = [0; I], D21 = [0, I], C1' D12 = 0, B1 D21' = 0,
D22 = 0), so gamma is feasible exactly when the two Hamiltonians have stabilizing solutions
X, Y >= 0 with rho(X Y) < gamma^2 (Doyle, Glover, Khargonekar, Francis 1989). That test uses
only scipy, not SLICOT.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.statespace.hygiene import hinf_norm, is_stable
from controllers.robust.synthesis.hinf import hinfsyn_verified

# seeds whose open-loop plants are unstable and where control.hinfsyn (sb10ad) goes wrong:
# 1: its controller destabilizes the loop; 3: it reports 6.866 but the loop norm is 33.7
_BAD_SEEDS = (1, 3)


def _normalized_plant(seed: int, n: int = 4, nw: int = 2, nz: int = 2):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    b1 = np.hstack([rng.standard_normal((n, nw)), np.zeros((n, 1))])
    b2 = rng.standard_normal((n, 1))
    c1 = np.vstack([rng.standard_normal((nz, n)), np.zeros((1, n))])
    c2 = rng.standard_normal((1, n))
    d = np.zeros((nz + 2, nw + 2))
    d[nz, nw + 1] = 1.0  # D12 = [0; 1]
    d[nz + 1, nw] = 1.0  # D21 = [0, 1]
    plant = control.ss(a, np.hstack([b1, b2]), np.vstack([c1, c2]), d)
    return plant, (a, b1, b2, c1, c2)


def _ric(h: np.ndarray, n: int) -> np.ndarray | None:
    eig = np.linalg.eigvals(h)
    if np.min(np.abs(eig.real)) < 1e-9 * max(1.0, np.max(np.abs(eig))):
        return None
    _, z, k = sla.schur(h, output="real", sort="lhp")
    if k != n or np.linalg.cond(z[:n, :n]) > 1e12:
        return None
    x = z[n:, :n] @ np.linalg.inv(z[:n, :n])
    return (x + x.T) / 2


def _dgkf_feasible(a, b1, b2, c1, c2, g: float) -> bool:  # type: ignore[no-untyped-def]
    n = a.shape[0]
    x = _ric(np.block([[a, b1 @ b1.T / g**2 - b2 @ b2.T], [-c1.T @ c1, -a.T]]), n)
    y = _ric(np.block([[a.T, c1.T @ c1 / g**2 - c2.T @ c2], [-b1 @ b1.T, -a]]), n)
    if x is None or y is None:
        return False
    if min(np.linalg.eigvalsh(x).min(), np.linalg.eigvalsh(y).min()) < -1e-9:
        return False
    return bool(np.max(np.abs(np.linalg.eigvals(x @ y))) < g**2)


def _dgkf_gamma_opt(mats, lo: float = 1e-2, hi: float = 1e5) -> float:  # type: ignore[no-untyped-def]
    while hi / lo - 1.0 > 1e-7:
        mid = np.sqrt(lo * hi)
        if _dgkf_feasible(*mats, mid):
            hi = mid
        else:
            lo = mid
    return hi


def _grid_norm(sys: control.StateSpace, z: np.ndarray) -> float:
    fr = np.moveaxis(sys(z), 2, 0)
    return float(np.max(np.linalg.svd(fr, compute_uv=False)[:, 0]))


@pytest.mark.parametrize("seed", _BAD_SEEDS)
def test_finds_true_optimum_where_control_hinfsyn_is_wrong(seed: int) -> None:
    plant, mats = _normalized_plant(seed)
    assert np.max(np.linalg.eigvals(mats[0]).real) > 0  # open-loop unstable
    g_opt = _dgkf_gamma_opt(mats)

    # plain control.hinfsyn: reported gamma at the optimum, but the controller is wrong
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k_ct, _, g_ct, _ = control.hinfsyn(plant, 1, 1)
    cl_ct = plant.lft(k_ct, nu=1, ny=1)
    achieved_ct = hinf_norm(cl_ct)[0]
    assert (not is_stable(cl_ct)) or achieved_ct > 1.05 * g_ct

    res = hinfsyn_verified(plant, 1, 1, backoff=1.02, tol=1e-3)
    # the bisection brackets the Riccati optimum from above within tol
    assert g_opt * (1 - 1e-6) <= res.gamma_bisect <= g_opt * (1 + 2e-3)
    # the returned design: stable loop, norm between the optimum and the backed-off gamma
    assert is_stable(res.closed_loop)
    assert g_opt * (1 - 1e-6) <= res.gamma <= 1.02 * res.gamma_bisect * (1 + 1e-4)
    w = np.logspace(-3, 3, 4001)
    assert _grid_norm(res.closed_loop, 1j * w) <= res.gamma * (1 + 1e-8)
    # every feasible entry of the log really verified, infeasible ones say why
    assert all(e.achieved <= e.gamma * (1 + 1e-4) for e in res.log if e.feasible)
    assert all(e.reason for e in res.log if not e.feasible)
    assert np.all(res.rcond > 0)


@pytest.mark.parametrize("seed", [0, 3])
def test_discrete_time_matches_bilinear_image_of_continuous_optimum(seed: int) -> None:
    # the bilinear (Tustin) map preserves H-inf norms and stability, so the discrete optimum
    # of the Tustin image equals the continuous DGKF optimum
    plant, mats = _normalized_plant(seed)
    g_opt = _dgkf_gamma_opt(mats)
    dt = 0.05
    res = hinfsyn_verified(control.c2d(plant, dt, "tustin"), 1, 1)
    assert res.K.dt == dt
    assert g_opt * (1 - 1e-6) <= res.gamma_bisect <= g_opt * (1 + 2e-3)
    assert is_stable(res.closed_loop)
    z = np.exp(1j * np.linspace(1e-4, np.pi, 20001))
    grid = _grid_norm(res.closed_loop, z)
    assert grid <= res.gamma * (1 + 1e-8)
    assert grid == pytest.approx(res.gamma, rel=1e-3)


def test_rejects_rank_deficient_d12() -> None:
    plant, _ = _normalized_plant(0)
    d = plant.D.copy()
    d[2, 3] = 0.0
    with pytest.raises(RobustControlError, match="D12"):
        hinfsyn_verified(control.ss(plant.A, plant.B, plant.C, d), 1, 1)


def test_rejects_rank_deficient_d21() -> None:
    plant, _ = _normalized_plant(0)
    d = plant.D.copy()
    d[3, 2] = 0.0
    with pytest.raises(RobustControlError, match="D21"):
        hinfsyn_verified(control.ss(plant.A, plant.B, plant.C, d), 1, 1)


def test_rejects_unstabilizable_plant() -> None:
    a = np.diag([1.0, -1.0])
    b = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])  # unstable mode not reached by u
    c = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    with pytest.raises(RobustControlError, match="not stabilizable"):
        hinfsyn_verified(control.ss(a, b, c, d), 1, 1)


@pytest.mark.parametrize(("nmeas", "ncon"), [(0, 1), (1, 3), (3, 1)])
def test_rejects_bad_channel_counts(nmeas: int, ncon: int) -> None:
    plant, _ = _normalized_plant(0)
    with pytest.raises(RobustControlError):
        hinfsyn_verified(plant, nmeas, ncon)


def test_infeasible_problem_raises_synthesis_error_with_context() -> None:
    # an unpenalized integrator: [A - jwI, B2; C1, D12] loses rank at w = 0 (assumption A3)
    a = np.zeros((1, 1))
    b = np.array([[1.0, 0.0, 1.0]])
    c = np.array([[0.0], [0.0], [1.0]])
    d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    with pytest.raises(SynthesisError, match=r"no feasible gamma; tried \d+ gammas"):
        hinfsyn_verified(control.ss(a, b, c, d), 1, 1)
