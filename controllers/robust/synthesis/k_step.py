"""The K step of D-K on a conditioned plant: balanced, frequency-scaled, gamma bisected.

The D-scaled plant ``D_L P D_R`` is handed to SLICOT in a realization that does not depend on
how ``P`` was posed (:func:`condition`): minimal and square-root balanced (``ab09md``, the
unstable part kept as it is), then time-scaled to unit geometric-mean pole modulus. Its
H-inf problem is the same (the norm is invariant under both), only better conditioned.

:func:`k_step` brackets gamma by the fitted peak ``ref`` and, when the bracket's top fails,
does not give the step up: the previous controller ``K_prev`` achieves the ab13dd norm
``gamma_up`` of the new scaled loop, so a verified gamma exists at or below it, and the step
bisects between the failed gamma and ``gamma_up``. When even that gives no verified SLICOT
controller, ``K_prev`` itself is the step's outcome (its norm certified by ab13dd). Used by
:mod:`controllers.robust.synthesis.log_fit`; see ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import control
import numpy as np
import slycot

from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.scalings.dscale import ChannelLayout, scaled_plant
from controllers.robust.statespace.hygiene import (
    balance_minimize,
    hinf_norm,
    is_discrete,
    validate_ss,
)
from controllers.robust.synthesis.hinf import HinfResult, hinfsyn_verified

__all__ = ["condition", "k_step"]

_LOG = logging.getLogger("controllers.robust.synthesis.musyn")
_BRACKET = (0.8, 1.05)  # gamma bracket of a K step, factors of the fitted peak
_UP_SLACK = 1.001  # the top of the fallback bracket, a factor of K_prev's norm


def condition(p: control.StateSpace) -> tuple[control.StateSpace, float]:
    """A balanced, frequency-scaled realization of a continuous plant, and its time scale.

    Returns ``(p_hat, w0)`` with ``p_hat(s) = p(w0 s)`` [``w0`` in rad/s]: a controller
    ``K_hat`` for ``p_hat`` is ``K(s) = K_hat(s / w0)`` for ``p`` (:func:`unscale`), with the
    same closed-loop H-inf norm. Discrete plants and plants without states come back as
    :func:`balance_minimize` leaves them, with ``w0 = 1``.
    """
    p = balance_minimize(p)
    a, b, c, d = validate_ss(p)
    n, m, q = a.shape[0], b.shape[1], c.shape[0]
    if n == 0 or is_discrete(p):
        return p, 1.0
    try:
        nr, ar, br, cr, _, _ = slycot.ab09md("C", "B", "N", n, m, q, a.copy(), b.copy(),
                                             c.copy(), alpha=0.0)
        a, b, c = ar[:nr, :nr], br[:nr, :m], cr[:q, :nr]
    except slycot.exceptions.SlycotError as exc:  # keep the tb01id-balanced realization
        _LOG.debug("condition: ab09md failed (%s), plant left as balance_minimize gives it", exc)
    mods = np.abs(np.linalg.eigvals(a)) if a.shape[0] else np.ones(1)
    mods = mods[mods > 1e-300]
    w0 = float(np.sqrt(mods.min() * mods.max())) if mods.size else 1.0
    r = math.sqrt(w0)
    return control.StateSpace(a / w0, b / r, c / r, d), w0


def unscale(k: control.StateSpace, w0: float) -> control.StateSpace:
    """``K(s) = K_hat(s / w0)`` for the controller ``k = K_hat`` of a time-scaled plant."""
    if w0 == 1.0 or k.nstates == 0:
        return k
    r = math.sqrt(w0)
    return balance_minimize(control.StateSpace(k.A * w0, k.B * r, k.C * r, k.D))


def _verified(ps: control.StateSpace, nmeas: int, ncon: int,
              opts: Mapping[str, Any]) -> HinfResult:
    """:func:`hinfsyn_verified` on the conditioned ``ps``; the result refers to ``ps`` itself."""
    ph, w0 = condition(ps) if not is_discrete(ps) else (ps, 1.0)
    res = hinfsyn_verified(ph, nmeas, ncon, **opts)
    if w0 == 1.0 and ph is ps:
        return res
    k = unscale(res.K, w0)
    cl = ps.lft(k, nu=ncon, ny=nmeas)
    achieved, _ = hinf_norm(cl)
    if not math.isfinite(achieved):  # cannot happen for a verified K_hat; refuse, never guess
        raise SynthesisError("k_step: the unscaled controller does not stabilize the plant")
    return replace(res, K=k, gamma=max(achieved, res.gamma), closed_loop=cl)


def k_step(p: control.StateSpace, fits: list[control.StateSpace] | None,
           layout: ChannelLayout, nmeas: int, ncon: int, hopts: Mapping[str, Any],
           ref: float | None, k_prev: control.StateSpace | None = None,
           max_evals: int | None = None) -> HinfResult:
    """Verified H-inf synthesis on ``D_L P D_R`` that does not give up on a failed gamma.

    Long only because of its parameter docs (the body is 28 lines).

    Parameters
    ----------
    p : control.StateSpace
        Generalized plant (unscaled).
    fits : list of control.StateSpace or None
        The D scalings (None: ``D = I``, the first step).
    layout : ChannelLayout
        Channels of each scaling.
    nmeas, ncon : int
        Measurements and controls.
    hopts : mapping
        Keyword arguments of :func:`hinfsyn_verified` (``gamma_max`` there wins over ``ref``).
    ref : float or None
        The fitted peak: the gamma bracket is ``[0.8, 1.05] * ref``.
    k_prev : control.StateSpace, optional
        The controller the fits were made for: its scaled norm ``gamma_up`` bounds the step's
        gamma from above, and it is the step's outcome when SLICOT verifies nothing below.
    max_evals : int, optional
        SLICOT calls allowed to the bracketed search (line-search candidates).

    Returns
    -------
    HinfResult
        The verified controller (``K_prev`` with its ab13dd norm as the last resort).

    Raises
    ------
    SynthesisError, RobustControlError
        When no controller is verified and there is no ``k_prev`` to fall back on.

    """
    ps = scaled_plant(p, fits, layout)
    kopts = dict(hopts)
    if ref is not None and "gamma_max" not in hopts:
        kopts.update(gamma_max=_BRACKET[1] * ref, gamma_min=_BRACKET[0] * ref)
    if max_evals is not None:
        kopts.update(max_evals=max_evals, raise_gamma=False)
    try:
        return _verified(ps, nmeas, ncon, kopts)
    except (SynthesisError, RobustControlError) as exc:
        if k_prev is None:
            raise
        first = exc
    cl_prev = ps.lft(k_prev, nu=ncon, ny=nmeas)
    gamma_up, _ = hinf_norm(cl_prev)
    if not math.isfinite(gamma_up):
        raise SynthesisError(f"k_step: the previous K does not stabilize the scaled plant; "
                             f"first failure: {first}") from first
    failed = float(kopts.get("gamma_max", gamma_up))
    if failed < gamma_up:  # bisect between the failed gamma and K_prev's norm
        kopts.update(gamma_max=_UP_SLACK * gamma_up, gamma_min=failed, raise_gamma=False)
        kopts.pop("max_evals", None)
        try:
            return _verified(ps, nmeas, ncon, kopts)
        except (SynthesisError, RobustControlError) as exc:
            _LOG.info("k_step: no verified gamma in [%.4g, %.4g] (%s); K_prev kept",
                      failed, gamma_up, exc)
    _LOG.info("k_step: K_prev kept at its scaled norm %.6g (first failure: %s)", gamma_up, first)
    return HinfResult(K=k_prev, gamma=gamma_up, gamma_bisect=gamma_up, closed_loop=cl_prev,
                      rcond=np.full(4, math.nan), log=())
