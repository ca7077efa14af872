"""D-K iteration on Skogestad & Postlethwaite's distillation robust-performance problem.

S&P (2005) Sec. 8.12.4: G(s) = [[87.8, -86.4], [108.2, -109.6]] / (75 s + 1), diagonal input
uncertainty w_I = (s + 0.2) / (0.5 s + 1), performance weight w_P = (s/M + wB) / (s + wB A)
with M = 2, wB = 0.05, A = 1e-4. Their D-K table: mu = 1.1798 after the first (H-inf) K step,
1.0275 and 1.0207 after the next two, 0.9975 after nine; mu = 0.974 for Lundstrom's optimal D.
The default D step (log-magnitude fits, extrapolating line search) must reach mu <= 1.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.robust.errors import RobustControlError
from controllers.robust.examples import distillation_plant
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import is_stable
from controllers.robust.synthesis.musyn import MusynResult, musyn

BLK = [[1, 0], [1, 0], [2, 2]]


@pytest.fixture(scope="module")
def result() -> MusynResult:
    return musyn(distillation_plant(), 2, 2, BLK, verbose=False)


def test_first_k_step_is_the_hinf_optimum_of_the_textbook(result: MusynResult) -> None:
    first = result.history[0]
    assert first.mu_upper == pytest.approx(1.1798, rel=0.01)
    assert first.gamma == pytest.approx(first.mu_upper, rel=0.01)  # D = I: gamma >= mu


def test_dk_iteration_lowers_mu(result: MusynResult) -> None:
    peaks = [h.mu_upper for h in result.history]
    assert len(peaks) >= 3
    assert peaks[1] < peaks[0] - 0.1  # the first D step removes most of the conservatism
    assert result.mu_peak == pytest.approx(min(peaks), rel=2e-3)  # best, not last
    assert result.mu_peak < 1.05  # textbook: 1.0207 after three iterations
    for h in result.history:
        assert h.mu_lower <= h.mu_upper * (1 + 1e-9)
        assert h.mu_lower >= 0.99 * h.mu_upper  # three complex blocks: bounds are tight
        assert h.gamma >= h.mu_upper * (1 - 1e-3)  # the scaled H-inf norm bounds mu
        assert h.seconds > 0 and h.controller_order >= 6  # plant order plus D-fit states


def test_controller_stabilizes_and_recomputed_mu_matches(result: MusynResult) -> None:
    p = distillation_plant()
    cl = p.lft(result.K, nu=2, ny=2)
    assert result.K.dt in (0, None)  # continuous like P
    assert is_stable(cl)
    w = np.logspace(-4, 2, 800)
    fresh = mussv(freqresp_batch(cl, w), BLK, w)
    assert fresh.peak == pytest.approx(result.mu_peak, rel=5e-3)
    # the ab13dd certificate on the D-scaled loop bounds mu at every frequency
    assert fresh.peak <= result.gamma * (1 + 1e-6)
    assert result.gamma <= result.mu_peak * 1.03


def test_reduced_controller_is_rechecked() -> None:
    res = musyn(distillation_plant(), 2, 2, BLK, max_iter=2, reduce_order=10, verbose=False,
                d_search=0)
    assert res.K.nstates <= 10
    cl = distillation_plant().lft(res.K, nu=2, ny=2)
    assert is_stable(cl)
    w = np.logspace(-4, 2, 400)
    fresh = mussv(freqresp_batch(cl, w), BLK, w)
    assert fresh.peak == pytest.approx(res.mu_peak, rel=5e-3)
    assert fresh.peak <= res.gamma * (1 + 1e-6)


def test_progress_table_printed(capsys: pytest.CaptureFixture[str]) -> None:
    musyn(distillation_plant(), 2, 2, BLK, max_iter=1, d_search=0)
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["Iter", "K", "step"]
    assert out[1].split()[0] == "1"


@pytest.mark.parametrize(
    ("blk", "match"),
    [([[1, 0], [2, 2]], "needs 3 \\+ nmeas"), ([[1, 0], [1, 0], [2, 3]], "needs")],
)
def test_rejects_structure_that_does_not_match_plant(blk: list[list[int]], match: str) -> None:
    with pytest.raises(RobustControlError, match=match):
        musyn(distillation_plant(), 2, 2, blk, verbose=False)


def test_rejects_bad_arguments() -> None:
    with pytest.raises(RobustControlError, match="fit_order"):
        musyn(distillation_plant(), 2, 2, BLK, fit_order=-1, verbose=False)
    with pytest.raises(RobustControlError, match="max_iter"):
        musyn(distillation_plant(), 2, 2, BLK, max_iter=0, verbose=False)


def test_failed_later_k_step_returns_the_best_iteration(monkeypatch) -> None:
    """A K step that fails on the D-scaled plant ends the loop with the best iteration."""
    import controllers.robust.synthesis.musyn as dk
    from controllers.robust.errors import SynthesisError

    real = dk.hinfsyn_verified
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise SynthesisError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(dk, "hinfsyn_verified", flaky)
    res = musyn(distillation_plant(), 2, 2, [[1, 0], [1, 0], [2, 2]], max_iter=5, verbose=False,
                fit_method="sb10yd")
    assert len(res.history) == 2
    assert res.mu_peak <= min(h.mu_upper for h in res.history) * 1.01


def test_log_path_keeps_the_previous_k_when_every_k_step_fails(monkeypatch) -> None:
    """When SLICOT verifies nothing on the scaled plants, each step keeps the previous K."""
    import controllers.robust.synthesis.k_step as ks
    from controllers.robust.errors import SynthesisError

    real = ks.hinfsyn_verified
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 1:
            raise SynthesisError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(ks, "hinfsyn_verified", flaky)
    res = musyn(distillation_plant(), 2, 2, BLK, max_iter=5, verbose=False, d_search=0)
    assert len(res.history) == 3 and res.best_iteration == 1  # no progress: the tol rule
    for h in res.history:  # the same K, its mu again
        assert h.mu_upper == pytest.approx(res.history[0].mu_upper, rel=1e-3)
    assert res.mu_peak == pytest.approx(res.history[0].mu_upper, rel=5e-3)


def test_default_beats_the_textbook_dk(result: MusynResult) -> None:
    """Below the textbook's D-K (0.9975 after nine iterations), the D search's row the best.

    No controller's mu is below its own lower bound (the bounds of the returned loop).
    """
    assert result.mu_peak <= 0.9975
    assert result.history[-1].evals > 0 and result.best_iteration == len(result.history)
    assert result.mu_peak >= result.bounds.peak_lower * (1 - 1e-9)


@pytest.mark.slow
def test_longer_d_search_reaches_the_optimal_d_value() -> None:
    """Within 1 % of S&P's optimal-D value 0.974 with 400 evaluations of the D search."""
    res = musyn(distillation_plant(), 2, 2, BLK, verbose=False, d_search=400)
    assert res.mu_peak <= 0.974 * 1.01
    w = np.logspace(-6, 4, 2000)
    fresh = mussv(freqresp_batch(distillation_plant().lft(res.K, nu=2, ny=2), w), BLK, w)
    assert fresh.peak <= res.gamma * (1 + 1e-6) and fresh.peak <= 0.974 * 1.01


def test_reduce_to_tolerance_keeps_mu(result: MusynResult) -> None:
    """Balanced truncation to the lowest order within 1 % of mu, re-verified."""
    from controllers.robust.structure.block_structure import BlockStructure
    from controllers.robust.synthesis.closed_loop import reduce_to_tolerance

    p = distillation_plant()
    kr = reduce_to_tolerance(p, result.K, 2, 2, BlockStructure.from_blk(BLK), result.omega,
                             None, 0.01)
    assert kr.nstates < result.K.nstates
    cl = p.lft(kr, nu=2, ny=2)
    assert is_stable(cl)
    w = np.logspace(-4, 2, 400)
    fresh = mussv(freqresp_batch(cl, w), BLK, w)
    assert fresh.peak <= result.mu_peak * 1.01 * (1 + 2e-3)


def test_rejects_bad_method_and_reduction() -> None:
    with pytest.raises(RobustControlError, match="fit_method"):
        musyn(distillation_plant(), 2, 2, BLK, fit_method="spline", verbose=False)
    with pytest.raises(RobustControlError, match="not both"):
        musyn(distillation_plant(), 2, 2, BLK, reduce_order=4, reduce_tol=0.01, verbose=False)


def test_single_full_block_is_hinf_synthesis() -> None:
    """One full block: no D to fit, mu equals the H-inf norm (1.1798 for distillation)."""
    res = musyn(distillation_plant(), 2, 2, [[4, 4]], max_iter=2, verbose=False)
    assert all(h.fit_orders == () for h in res.history)
    assert res.mu_peak == pytest.approx(1.1798, rel=0.01)
    assert res.gamma == pytest.approx(res.mu_peak, rel=1e-3)
