"""D-K with D scalings held constant on chosen blocks (``musyn(..., constant_blocks=...)``).

The D step is checked on a closed form (N = [[0, a], [b, 0]]: the constant D balances the two
peaks, the bound is their geometric mean); the synthesis on the distillation problem (its two
input channels as time-varying gains) is checked by recomputing its certificate independently.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.examples import distillation_plant
from controllers.robust.mu.constant import constant_d_bound
from controllers.robust.scalings.dscale import channel_layout
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.synthesis.musyn import MusynResult, musyn
from controllers.robust.synthesis.records import DKProblem
from controllers.robust.synthesis.time_varying import constant_d_step

BLK = [[1, 0], [1, 0], [2, 2]]


def _antidiagonal() -> control.StateSpace:
    a = control.ss(control.tf([1.0], [1.0, 0.2, 1.0]))  # peak 5.03 near 1 rad/s
    b = control.ss(control.tf([100.0], [1.0, 4.0, 100.0]))  # peak 2.55 near 9.6 rad/s
    return control.append(a, b) * control.ss([], [], [], [[0.0, 1.0], [1.0, 0.0]])


def test_d_step_balances_the_two_peaks() -> None:
    """Every block constant: one static gain d with d max|a| = max|b| / d on the grid."""
    structure = BlockStructure.from_blk([[1, 0], [1, 0]])
    prob = DKProblem(control.ss([], [], [], np.zeros((3, 3))), 1, 1, structure,
                     channel_layout(structure), False, None, 2, 6, 0.01, {}, False)
    w = np.logspace(-1, 2, 400)
    m = freqresp_batch(_antidiagonal(), w)
    top_a, top_b = np.max(np.abs(m[:, 0, 1])), np.max(np.abs(m[:, 1, 0]))
    fits, orders, fitted, res = constant_d_step(prob, m, w, (0,))
    assert orders == (0,) and fits[0].nstates == 0
    assert float(fits[0].D[0, 0]) == pytest.approx(np.sqrt(top_b / top_a), rel=1e-4)
    assert fitted == pytest.approx(np.sqrt(top_a * top_b), rel=1e-5)
    assert res.bound == pytest.approx(fitted, rel=1e-9)


@pytest.fixture(scope="module")
def held() -> MusynResult:
    return musyn(distillation_plant(), 2, 2, BLK, max_iter=3, fit_order=2,
                 constant_blocks=[0, 1], verbose=False)


def test_certificate_is_the_constant_d_bound_recomputed(held: MusynResult) -> None:
    """gamma (ab13dd on the loop scaled by static D) is the constant-D bound of the loop."""
    cl = distillation_plant().lft(held.K, nu=2, ny=2)
    fresh = constant_d_bound(cl, BLK, held.omega)
    assert fresh.confirmed
    assert held.gamma >= fresh.bound * (1 - 1e-4)  # no constant D does better (search tol)
    assert held.gamma == pytest.approx(fresh.bound, rel=2e-3)
    assert held.mu_peak <= held.gamma * (1 + 1e-6)  # LTI mu is below the TV bound
    assert all(order == 0 for it in held.history for order in it.fit_orders)


def test_free_blocks_keep_fitted_scalings() -> None:
    """One block constant, one free: gamma bounds the grid's mixed bound from above."""
    res = musyn(distillation_plant(), 2, 2, BLK, max_iter=2, fit_order=2, constant_blocks=[0],
                verbose=False)
    cl = distillation_plant().lft(res.K, nu=2, ny=2)
    fresh = constant_d_bound(cl, BLK, res.omega, constant=[0, 2])
    assert res.gamma >= fresh.bound * (1 - 1e-4)
    assert fresh.bound >= res.mu_peak * (1 - 1e-4)
    assert [it.fit_orders[0] for it in res.history] == [0] * len(res.history)


def test_constant_blocks_refuse_the_log_fits() -> None:
    with pytest.raises(RobustControlError, match="sb10yd"):
        musyn(distillation_plant(), 2, 2, BLK, max_iter=1, constant_blocks=[0],
              fit_method="log", verbose=False)
