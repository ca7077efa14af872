"""D-K that holds however the distillation problem is posed (issue 25).

Skogestad & Postlethwaite Sec. 8.12.4 posed six ways (:func:`distillation_formulations`): three
grids of 60-300 points over 1e-3..1e3 rad/s, the minimal and a non-minimal realization, dense
state-coordinate changes. The transfer function is the same, so every member must reach
mu <= 1 (the textbook: 0.9975 after nine D-K iterations), checked by ``mussv`` on a grid 4x
denser than the synthesis grid and bounded by the ab13dd certificate at every frequency, and no
K step may fail (fall back on the previous controller). The K step's parts are checked against
theory: the conditioned plant has the same H-inf optimum (1.1798 with D = I, the textbook's
first iteration), a failed gamma is bisected to a verified one between the optimum and the
previous controller's norm, and the fallback is that controller with its exact scaled norm.
"""

from __future__ import annotations

import logging

import control
import numpy as np
import pytest

import controllers.robust.synthesis.k_step as ks
from controllers.robust.errors import SynthesisError
from controllers.robust.examples import (
    DISTILLATION_BLK,
    change_coordinates,
    distillation_formulations,
    distillation_plant,
)
from controllers.robust.mu.mussv import mussv
from controllers.robust.scalings.dscale import channel_layout, scaled_plant
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import hinf_norm, is_stable
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.synthesis.d_search import _gamma_opt
from controllers.robust.synthesis.hinf import hinfsyn_verified
from controllers.robust.synthesis.musyn import musyn

LAYOUT = channel_layout(BlockStructure.from_blk(DISTILLATION_BLK))
FAILED = ("a K step failed", "K_prev kept", "no verified gamma")
HINF_OPT = 1.1798  # S&P Table 8.2, iteration 1 (D = I)


def _check_member(p, w, caplog) -> float:  # type: ignore[no-untyped-def]
    """musyn on one member: mu <= 1 on the 4x grid, below the certificate, no failed K step."""
    with caplog.at_level(logging.INFO, logger="controllers.robust.synthesis.musyn"):
        res = musyn(p, 2, 2, DISTILLATION_BLK, omega=w, verbose=False)
    failures = [r.getMessage() for r in caplog.records if any(f in r.getMessage() for f in FAILED)]
    assert failures == []
    cl = p.lft(res.K, nu=2, ny=2)
    assert is_stable(cl)
    dense = np.logspace(np.log10(w[0]), np.log10(w[-1]), 4 * w.size)
    mu = mussv(freqresp_batch(cl, dense), DISTILLATION_BLK, dense)
    assert mu.peak <= 1.0
    assert mu.peak <= res.gamma * (1.0 + 1e-6)  # the certificate bounds mu everywhere
    assert mu.peak_lower >= 0.99 * mu.peak  # three complex blocks: the bounds meet
    assert res.history[0].mu_upper == pytest.approx(HINF_OPT, rel=0.01)
    return float(mu.peak)


def test_the_issue_formulation_reaches_mu_below_one(caplog) -> None:  # type: ignore[no-untyped-def]
    """The held-out formulation of issue 25: a 60-point grid and a changed realization."""
    p, w = distillation_formulations()["coordinates/60"]
    _check_member(p, w, caplog)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(distillation_formulations()))
def test_every_formulation_reaches_mu_below_one(name: str, caplog) -> None:  # type: ignore[no-untyped-def]
    p, w = distillation_formulations()[name]
    _check_member(p, w, caplog)


def test_conditioning_keeps_the_hinf_optimum() -> None:
    """The balanced, time-scaled realization has the same optimum in any coordinates."""
    for p in (distillation_plant(), change_coordinates(distillation_plant(minimal=False))):
        ph, w0 = ks.condition(p)
        assert w0 > 0 and ph.nstates == 6  # minimal: the non-minimal lags are gone
        w = np.logspace(-4, 3, 30)
        ref = freqresp_batch(p, w)
        np.testing.assert_allclose(freqresp_batch(ph, w / w0), ref, rtol=1e-6,
                                   atol=1e-9 * np.abs(ref).max())
        assert _gamma_opt(ph, 2, 2, 1.15) == pytest.approx(HINF_OPT, rel=0.01)  # within 5 %


def test_failed_gamma_is_bisected_up_to_the_previous_controller() -> None:
    """A bracket below the optimum fails; the step bisects to [optimum, ||K_prev loop||]."""
    p = distillation_plant()
    opt = hinfsyn_verified(p, 2, 2, backoff=1.0).gamma_bisect  # optimum within 1e-3 above
    k_prev = hinfsyn_verified(p, 2, 2, backoff=1.5).K  # a poorer controller, gamma ~ 1.5 opt
    gamma_up = hinf_norm(p.lft(k_prev, nu=2, ny=2))[0]
    opts = {"backoff": 1.0}
    with pytest.raises(SynthesisError):  # the bracket's top (1.05 * 0.8) is infeasible
        ks.k_step(p, None, LAYOUT, 2, 2, opts, 0.8, None, max_evals=14)
    res = ks.k_step(p, None, LAYOUT, 2, 2, opts, 0.8, k_prev, max_evals=14)
    assert res.K is not k_prev and res.log  # a SLICOT controller, not the fallback
    assert opt / 1.001 <= res.gamma <= gamma_up * 1.001 and gamma_up > 1.2 * opt
    assert hinf_norm(p.lft(res.K, nu=2, ny=2))[0] == pytest.approx(res.gamma, rel=1e-6)


def test_fallback_is_the_previous_controller_with_its_scaled_norm(monkeypatch) -> None:
    """When SLICOT verifies nothing, K_prev is the step, at the ab13dd norm of its scaled loop."""
    p = distillation_plant()
    k_prev = hinfsyn_verified(p, 2, 2).K
    fits = [control.ss([], [], [], [[2.0]]), control.ss([], [], [], [[0.5]])]  # constant D

    def fail(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise SynthesisError("injected")

    monkeypatch.setattr(ks, "hinfsyn_verified", fail)
    res = ks.k_step(p, fits, LAYOUT, 2, 2, {}, 1.0, k_prev)
    assert res.K is k_prev
    exact = hinf_norm(scaled_plant(p, fits, LAYOUT).lft(k_prev, nu=2, ny=2))[0]
    assert res.gamma == pytest.approx(exact, rel=1e-9)
    wf = np.logspace(-4, 3, 200)  # ... which bounds sigma_max(D M D^-1) on any grid
    m = freqresp_batch(p.lft(k_prev, nu=2, ny=2), wf)
    d = np.array([2.0, 0.5, 1.0, 1.0])
    assert np.linalg.svd(d[:, None] * m / d[None, :], compute_uv=False)[:, 0].max() <= res.gamma


def test_d_search_is_refused_off_the_log_path() -> None:
    from controllers.robust.errors import RobustControlError

    with pytest.raises(RobustControlError, match="d_search needs the 'log'"):
        musyn(distillation_plant(), 2, 2, DISTILLATION_BLK, fit_order=2, d_search=10)
    with pytest.raises(RobustControlError, match="d_search must be an int >= 0"):
        musyn(distillation_plant(), 2, 2, DISTILLATION_BLK, d_search=-1)
