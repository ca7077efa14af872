"""The mu lower bound's worst-case Delta of a certified design, mapped back to mass scales.

The stored designs model the mass/inertia uncertainty as an *input-multiplicative complex
cover*: the plant is G0 (I + w_I(s) Delta_p) with Delta_p a full complex 3x3 block,
||Delta_p|| <= 1 (``testbed/design/plants.py``: up = u + wd, wd = Delta_p zd, zd = W_I u).
``mussv`` on the design's closed loop N = F_l(P, K) gives, at the frequency w* of its largest
lower bound mu_l, a structured Delta with det(I - N(jw*) Delta) = 0 and ||Delta|| = 1 / mu_l.
Its Delta_p block, scaled onto the unit ball the certificate covers (mu_l Delta_p), is the
worst input-multiplicative error the certificate admits: E* = w_I(jw*) mu_l Delta_p.

The map, where it exists, is a least-squares fit, not an inverse: a mass/inertia change p
(six real factors minus one) moves MuJoCo's linearization G(p) of the outer loop, and its
relative error E(p) = G(0)^-1 (G(p) - G(0)) at z = exp(j w* T) is, to first order,
sum_j p_j J_j with J_j the secant over the box (central differences at +-spread). The fit
minimizes sum_t ||sum_j p_j J_j(t) - E*||_F over the linearization times of the cover
(:data:`testbed.design.uncertainty.FAMILY_TIMES`), p in the box (``scipy.optimize.lsq_linear``).
Six real parameters cannot express a general complex 3x3 block (18 real numbers per
frequency), so the fit's relative residual says how much of E* the physical box can express;
the fitted scales are simulated as one more candidate either way. No map exists for a design
without the Delta_p block (``hinf``) or a scenario with no mass spread.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.registry import SYNTHESIZED_DIR
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from testbed.design.identify import linearize_outer_loop
from testbed.design.stored import analysis_file, load_analysis
from testbed.design.uncertainty import FAMILY_TIMES
from testbed.study.falsify.space import SearchSpace

#: Controller -> the stored design whose certificate covers it (the cascades' linear part).
CERTIFIED_DESIGN: dict[str, str] = {
    "mu": "mu", "mu_cbf": "mu", "mu_cbf_aw": "mu", "mu_cbf_bc": "mu", "mu_proj": "mu",
    "dsa_mu": "dsa_mu", "dsa_mu_task": "dsa_mu_task", "dsa_mu_literal": "dsa_mu_literal"}
_SCALES = [f"{f}[{i}]" for f in ("mass_scale", "inertia_scale") for i in range(3)]


def worst_delta(design: str) -> dict[str, Any] | None:
    """The certificate and mussv's achieving Delta_p of ``design`` (None without Delta_p)."""
    stored = load_analysis(SYNTHESIZED_DIR, design)
    blk, omega = stored["blk"], np.asarray(stored["omega"], dtype=float)
    if blk[0] != [3, 3] or len(blk) < 2:
        return None
    bounds = mussv(stored["N"], blk, omega=omega)
    lower = np.asarray(bounds.lower)
    k = int(np.argmax(lower))
    mu_l = float(lower[k])
    delta_p = np.asarray(bounds.delta[k][:3, :3])
    w_i = freqresp_batch(stored["P"], omega[k:k + 1])[0][:3, -stored["ncon"]:]
    return {"design": design, "mu_upper_peak": float(bounds.peak), "certified":
            bool(bounds.peak < 1.0), "mu_lower_peak": mu_l, "omega_rad_s": float(omega[k]),
            "w_i": complex(np.mean(np.diag(w_i))),
            "w_i_offdiag": float(np.max(np.abs(w_i - np.diag(np.diag(w_i))))),
            "delta_p": delta_p, "delta_norm": float(np.linalg.norm(bounds.delta[k], 2))}


def _relative_errors(space: SearchSpace, omega: float) -> tuple[np.ndarray, list[float]]:
    """J: (times, 6, 3, 3) secant relative errors per unit p_j at exp(j omega T); the spreads."""
    dims = {d.name: d for d in space.dimensions}
    half = [0.5 * (dims[n].high - dims[n].low) for n in _SCALES]
    z = np.array([omega])
    out = []
    for t in FAMILY_TIMES:
        g0 = freqresp_batch(linearize_outer_loop(space.base, t), z)[0]
        rows = []
        for j, h in enumerate(half):
            step = np.zeros(6)
            step[j] = h
            plus, minus = (freqresp_batch(linearize_outer_loop(
                space.base, t, mass_scale=1 + s[:3], inertia_scale=1 + s[3:]), z)[0]
                for s in (step, -step))
            rows.append(np.linalg.solve(g0, plus - minus) / (2 * h))
        out.append(rows)
    return np.array(out), half


def fit_scales(jac: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray
               ) -> tuple[np.ndarray, float, float]:
    """Box-bounded least squares: p minimizing sum_t ||sum_j p_j jac[t, j] - target||_F.

    Parameters
    ----------
    jac : complex array (T, P, 3, 3)
        Relative error per unit parameter, per linearization time.
    target : complex array (3, 3)
        The error to express.
    lo, hi : arrays (P,)
        Bounds of p (a parameter with lo == hi is held at 0).

    Returns
    -------
    p : array (P,); relative residual ||fit - target|| / ||target||; cosine of fit and target.

    """
    from scipy.optimize import lsq_linear

    ntimes, npar = jac.shape[:2]
    a = jac.transpose(0, 2, 3, 1).reshape(ntimes * 9, npar)
    b = np.tile(target.reshape(9), ntimes)
    a_real, b_real = np.vstack([a.real, a.imag]), np.concatenate([b.real, b.imag])
    free = hi > lo
    p = np.zeros(npar)
    if free.any():
        p[free] = lsq_linear(a_real[:, free], b_real, bounds=(lo[free], hi[free]),
                             method="bvls").x
    fit = a_real @ p
    residual = float(np.linalg.norm(fit - b_real) / np.linalg.norm(b_real))
    cosine = float(fit @ b_real / ((np.linalg.norm(fit) * np.linalg.norm(b_real)) or 1.0))
    return p, residual, cosine


def mu_candidate(space: SearchSpace, controller: str) -> dict[str, Any] | None:
    """The mass/inertia scales that best express the certified design's worst Delta.

    Returns None when ``controller`` has no certified design (see :data:`CERTIFIED_DESIGN`),
    the design has no Delta_p block, or the box has no mass/inertia spread. Otherwise a dict
    with the certificate, the target E*, the fitted scales (``values``: the whole point, the
    other dimensions nominal) and the fit's relative residual.
    """
    design = CERTIFIED_DESIGN.get(controller, controller)
    if not analysis_file(SYNTHESIZED_DIR, design).is_file():
        return None
    worst = worst_delta(design)
    dims = {d.name: d for d in space.dimensions}
    if worst is None or not any(dims[n].searched for n in _SCALES):
        return None
    target = worst["w_i"] * worst["mu_lower_peak"] * worst["delta_p"]
    jac, half = _relative_errors(space, worst["omega_rad_s"])
    lo = np.array([dims[n].low - 1.0 for n in _SCALES])
    hi = np.array([dims[n].high - 1.0 for n in _SCALES])
    p, residual, cosine = fit_scales(jac, target, lo, hi)
    values = {d.name: d.nominal for d in space.dimensions}
    values.update({n: 1.0 + float(pj) for n, pj in zip(_SCALES, p, strict=True)})
    return worst | {
        "controller": controller, "delta_p": _pairs(worst["delta_p"]),
        "w_i": [worst["w_i"].real, worst["w_i"].imag],
        "target_norm": float(np.linalg.norm(target, 2)), "fit_times_s": list(FAMILY_TIMES),
        "secant_half_range": half, "relative_residual": residual, "cosine": cosine,
        "at_box_edge": [bool(abs(pj) >= h - 1e-12) for pj, h in zip(p, half, strict=True)],
        "values": values}


def _pairs(m: np.ndarray) -> list[list[list[float]]]:
    """A complex matrix as [[re, im], ...] rows (JSON-ready)."""
    return [[[float(v.real), float(v.imag)] for v in row] for row in m]


def verdict(mapped: dict[str, Any], worst_metrics: dict[str, Any]) -> dict[str, Any]:
    """Whether the worst case found is consistent with the design's certificate.

    A certificate (mu upper peak < 1) claims robust stability and weighted tracking
    performance of the design's own loop for every plant in the input-multiplicative cover,
    which by construction covers the box's sampled linearizations. In MuJoCo that can be
    contradicted by a worst case of *that loop* that diverges or stops tracking (a recorded
    failure). It cannot be contradicted by a cascade built on the design (``mu_cbf``: the CBF
    filter is outside mu analysis), nor by a barrier violation (min h < 0): the certificate of
    ``mu`` has no safety channel, and that of the DSA designs bounds a linearized barrier
    signal, not the nonlinear barrier with a belief error.
    """
    failed = worst_metrics.get("failure") is not None or bool(worst_metrics.get("diverged"))
    own = mapped.get("controller", mapped["design"]) == mapped["design"]
    consistent = not (mapped["certified"] and own and failed)
    if not mapped["certified"]:
        note = "no certificate to contradict (mu upper peak >= 1)"
    elif not consistent:
        note = "INCONSISTENT: the certified loop fails inside the covered box"
    elif not own:
        note = (f"not covered: the certificate of {mapped['design']} is for its linear loop, "
                f"not the filter of {mapped['controller']}; the worst case "
                + ("fails" if failed else "stays stable and tracking"))
    else:
        note = "consistent: the worst case stays stable and tracking, as the certificate claims"
    return {"certified": mapped["certified"], "covers_controller": own,
            "worst_case_failed": failed, "consistent": consistent, "note": note}
