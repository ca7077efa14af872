"""The belief-aware ideal tracker: projection onto {h_believed >= m} (testbed.arm.projection).

The known answer: a straight line at distance d from the centre of a disc of radius r, sampled
uniformly in x on [-L, L]. Inside the chord |x| < a = sqrt(r^2 - d^2) the error is
f(x) = r - sqrt(x^2 + d^2), so

    int_{-a}^{a} f^2 dx = 2 (d^2 a + a^3 / 3 - r d^2 asinh(a / d)),

and the discrete mean of f^2 over the n + 1 samples equals (trapezoid sum) / (2 L + dx) (f
vanishes at both ends). g = f^2 is C^1 at +-a (g = g' = 0 there) and C^2 elsewhere, so the
trapezoid error is at most (2 a + 2 dx) dx^2 max|g''| / 12 (every interval that meets the chord);
the test's tolerance is twice that (max|g''| is taken on the samples), divided by 2 L + dx.
"""

from __future__ import annotations

import numpy as np
import pytest

from testbed.arm.projection import TIE_DIRECTION, disc_barrier, project_outside_disc
from testbed.errors import ScenarioError
from testbed.study.frontier.ideal import ideal_tracker


def _line_mse_exact(d: float, r: float, half_length: float, dx: float) -> float:
    a = np.sqrt(r * r - d * d)
    integral = 2 * (d * d * a + a**3 / 3 - r * d * d * np.arcsinh(a / d))
    return float(integral / (2 * half_length + dx))


@pytest.mark.parametrize(("d", "margin"), [(0.17, 0.0), (0.12, 0.01), (0.02, 0.005)])
def test_line_through_a_disc_has_the_closed_form_rmse(d: float, margin: float) -> None:
    ring, half, n = 0.2, 0.5, 100_000
    r = ring + margin
    x = np.linspace(-half, half, n + 1)
    dx = x[1] - x[0]
    p = np.stack([x, np.full_like(x, d)], axis=1)
    centre = np.zeros(2)
    err = np.linalg.norm(project_outside_disc(p, centre, ring, margin) - p, axis=1)
    xa = x[np.abs(x) < np.sqrt(r * r - d * d)]
    g2 = 2 * (xa / np.hypot(xa, d)) ** 2 - 2 * (r - np.hypot(xa, d)) * d * d / np.hypot(xa, d) ** 3
    a = np.sqrt(r * r - d * d)
    tol = 2 * (2 * a + 2 * dx) * dx**2 * np.max(np.abs(g2)) / 12 / (2 * half + dx)  # 2: safety
    exact = _line_mse_exact(d, r, half, dx)
    assert np.mean(err**2) == pytest.approx(exact, abs=tol)
    assert tol < 1e-5 * exact  # the check is tight: discretization error only
    study = ideal_tracker(p, x, centre[None], centre[None], ring, [margin])
    assert study["rmse_m"][0, 0] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-9)


def test_a_path_that_never_enters_is_not_moved() -> None:
    theta = np.linspace(0, 2 * np.pi, 1001)
    p = 0.5 * np.stack([np.cos(theta), np.sin(theta)], axis=1)  # far from a disc of 0.2 at (0, 0)
    centre = np.array([0.0, 0.0])
    proj = project_outside_disc(p, centre, 0.2, 0.05)
    assert np.array_equal(proj, p)
    out = ideal_tracker(p, theta, centre[None], centre[None], 0.2, [0.0, 0.05])
    assert np.all(out["rmse_m"] == 0.0)
    assert np.all(np.isnan(out["window_rmse_m"]))  # never inside: no obstacle window
    assert out["min_h_m"][0, 0] == pytest.approx(0.3, abs=1e-12)


def test_projected_points_are_safe_idempotent_and_outside_points_stay() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.4, 0.4, size=(20_000, 2))
    centres = rng.normal(0.0, 0.01, size=(7, 1, 2))  # broadcast: 7 believed centres
    for margin in (0.0, 0.0075, 0.03):
        proj = project_outside_disc(p, centres, 0.2, margin)
        assert proj.shape == (7, 20_000, 2)
        assert np.min(disc_barrier(proj, centres, 0.2)) >= margin - 1e-12
        again = project_outside_disc(proj, centres, 0.2, margin)
        assert np.max(np.abs(again - proj)) <= 1e-12
        outside = disc_barrier(p[None], centres, 0.2) >= margin
        assert np.array_equal(proj[outside], np.broadcast_to(p, proj.shape)[outside])
        inside = ~outside
        moved = np.linalg.norm(proj - p, axis=-1)[inside]
        gap = margin - disc_barrier(p[None], centres, 0.2)[inside]
        assert np.allclose(moved, gap, atol=1e-12)  # radial: moved by exactly the deficiency


def test_the_centre_goes_along_the_tie_direction() -> None:
    centre = np.array([1.0, 0.2])
    proj = project_outside_disc(centre[None], centre, 0.2, 0.01)
    assert np.allclose(proj[0], centre + 0.21 * np.asarray(TIE_DIRECTION), atol=1e-15)


def test_closed_form_matches_the_explicit_projection() -> None:
    rng = np.random.default_rng(5)
    t = np.linspace(0, 2.0, 2001)
    p = np.stack([np.cos(t) * 0.3, np.sin(t) * 0.3], axis=1)
    true = np.tile([0.25, 0.15], (40, 1))
    believed = true + rng.normal(0, 0.01, size=(40, 2))
    believed[0] = p[700]  # a believed centre exactly on a reference step: the tie rule
    margins = [0.0, 0.004, 0.02]
    out = ideal_tracker(p, t, believed, true, 0.2, margins)
    h_ref = disc_barrier(p, true[0], 0.2)
    inside = np.flatnonzero(h_ref < 0)
    window = np.abs(t[:, None] - t[inside][None]).min(axis=1) <= 0.3 + 1e-9
    for i, m in enumerate(margins):
        proj = project_outside_disc(p[None], believed[:, None], 0.2, m)
        sq = np.sum((proj - p) ** 2, axis=-1)
        assert np.allclose(out["rmse_m"][:, i], np.sqrt(sq.mean(axis=1)), rtol=1e-9, atol=1e-12)
        assert np.allclose(out["window_rmse_m"][:, i], np.sqrt(sq[:, window].mean(axis=1)),
                           rtol=1e-9, atol=1e-12)
        min_h = disc_barrier(proj, true[:, None], 0.2).min(axis=1)
        assert np.allclose(out["min_h_m"][:, i], min_h, atol=1e-12)


def test_bad_margins_are_refused() -> None:
    with pytest.raises(ScenarioError):
        project_outside_disc(np.zeros((1, 2)), np.ones(2), 0.2, -0.01)
    with pytest.raises(ScenarioError):
        ideal_tracker(np.zeros((2, 2)), np.arange(2.0), np.ones((1, 2)), np.ones((1, 2)), 0.2, [])
