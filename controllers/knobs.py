"""The one safety knob of each safety-aware controller, so designs can be compared at equal safety.

Every safety-aware family exposes a single margin [m] that trades tracking for clearance:

=====================  ============================================================
controller             knob
=====================  ============================================================
LTI with a safety      ``h_act``: the activation level of the safety signal
signal (``dsa_mu``)    s = max(0, h_act - h) J^+ n (sidecar ``input_params``)
CBF filter             ``d_m``: the filter keeps h >= d_m (``distance_margin``)
(``mu_cbf``, ...)
MPC (``mpc``,          ``d_m``: the obstacle rows keep h >= d_m (``distance_margin``)
``mpc_torque``)        (``mpc_torque``: a subclass of MPC, the same knob)
``pd_repulsive``       ``h_act``: the activation level of the repulsive term
``mu_proj``            ``m``: the margin of the projected reference, h_believed >= m
=====================  ============================================================

:func:`with_margin` returns a fresh controller with the knob set; the controller's class,
gains and stored matrices are otherwise unchanged. Controllers without a safety mechanism
(``pd``, ``ctc``, ``hinf``, ``mu``) have no knob.

Every knob value passes one rule, :func:`check_margin` (a finite number in [0, 0.5] m, > 0 for
an activation level; a bool, a string or NaN is refused): ``run --margin``, ``NAME@M`` (in
``run``, ``montecarlo``, ``falsify``), ``frontier --grid`` and a stored sidecar's
``activation_m`` all go through it (it is defined in :mod:`controllers.lti.sidecar`, below
this module, and named here).
"""

from __future__ import annotations

import copy
import dataclasses

from controllers.base import Controller
from controllers.baselines import StaticRepulsive
from controllers.lti.executor import LTIController
from controllers.lti.inverse_dynamics import InverseDynamics
from controllers.lti.sidecar import MAX_MARGIN_M, check_margin, parse_margin
from controllers.mpc.controller import MPC
from controllers.safety.cbf.filter import CBFFilter
from controllers.safety.governor import ReferenceGovernor
from controllers.safety.hocbf import HOCBFComputedTorque
from testbed.errors import ControllerError

__all__ = ["MAX_MARGIN_M", "SAFETY_GROUP", "check_margin", "knob_name", "margin_of",
           "parse_margin", "with_margin"]
#: The measurement group whose activation is an LTI controller's knob.
SAFETY_GROUP = "safety_signal"


def knob_name(controller: Controller) -> str | None:
    """What the margin of ``controller`` means ("h_act", "d_m"), or None if it has no knob."""
    if isinstance(controller, InverseDynamics):  # a torque-level design: its LTI part's knob
        return knob_name(controller.inner)
    if isinstance(controller, LTIController):
        return "h_act" if SAFETY_GROUP in controller.spec.inputs else None
    if isinstance(controller, StaticRepulsive):
        return "h_act"
    if isinstance(controller, CBFFilter | MPC | HOCBFComputedTorque):
        return "d_m"
    if isinstance(controller, ReferenceGovernor):
        return "m"
    return None


def margin_of(controller: Controller) -> float | None:
    """The current value of the knob [m], or None for a controller without one."""
    if isinstance(controller, InverseDynamics):
        return margin_of(controller.inner)
    if isinstance(controller, LTIController):
        params = controller.spec.input_params.get(SAFETY_GROUP)
        return None if params is None else float(params["activation_m"])
    if isinstance(controller, StaticRepulsive):
        return controller.activation_m
    if isinstance(controller, CBFFilter | MPC | HOCBFComputedTorque):
        return controller.distance_margin
    if isinstance(controller, ReferenceGovernor):
        return controller.margin
    return None


def with_margin(controller: Controller, margin: float) -> Controller:
    """A fresh copy of ``controller`` with its safety knob at ``margin`` [m].

    Raises
    ------
    ControllerError
        If the controller has no safety knob, or the margin breaks :func:`check_margin`.

    """
    name = knob_name(controller)
    if name is None:
        raise ControllerError(f"{controller.name} has no safety knob (only safety-aware "
                              "controllers do: an LTI design with a safety signal, a CBF "
                              "filter, MPC, pd_repulsive)")
    margin = check_margin(margin, name, controller.name)
    if isinstance(controller, InverseDynamics):
        inner = with_margin(controller.inner, margin)
        assert isinstance(inner, LTIController)
        return InverseDynamics(inner)
    if isinstance(controller, LTIController):
        spec = controller.spec
        params = dict(spec.input_params)
        params[SAFETY_GROUP] = {**params[SAFETY_GROUP], "activation_m": float(margin)}
        return LTIController(dataclasses.replace(spec, input_params=params))
    out = copy.deepcopy(controller)
    if isinstance(out, StaticRepulsive):
        out.activation_m = float(margin)
    elif isinstance(out, ReferenceGovernor):
        out.margin = float(margin)
    elif isinstance(out, CBFFilter | MPC | HOCBFComputedTorque):
        out.distance_margin = float(margin)
    return out
