"""What each registered controller is, in one line, and its safety knob: name, unit, default.

``python -m testbed list`` prints :func:`catalog_line` for every controller: its description
(:data:`DESCRIPTIONS`; a stored design of no listed name says so), its command level and its
knob (:mod:`controllers.knobs`) with the default value it is built with [m], or "no knob".
"""

from __future__ import annotations

from controllers.base import Controller
from controllers.knobs import knob_name, margin_of

#: One line per registered name: what the controller is (docs/baselines.md, docs/formulation.md).
DESCRIPTIONS: dict[str, str] = {
    "pd": "velocity PD on the joint error, no safety layer",
    "pd_repulsive": "velocity PD plus a static repulsive term near the obstacle",
    "ctc": "computed torque on the nominal model, no safety layer",
    "ctc_hocbf": "computed torque behind a high-order CBF (the torque-level cascade)",
    "mpc": "linear MPC on the identified outer-loop model, joint-space cost, obstacle rows",
    "mpc_task": "mpc with the tracking error weighted in task space",
    "mpc_torque": "MPC on the acceleration model of paper_torque, torque out",
    "pd_cbf": "velocity PD behind the CBF-QP safety filter",
    "mu_cbf": "mu behind the CBF-QP safety filter (the paper's cascade)",
    "mu_cbf_aw": "mu_cbf with model recovery anti-windup (the strongest cascade)",
    "mu_cbf_bc": "mu_cbf with back-calculation anti-windup (an ablation)",
    "mu_proj": "mu on the reference projected onto the believed safe set (a reference governor)",
    "hinf": "H-infinity mixed sensitivity design, no uncertainty, no safety layer",
    "mu": "classical D-K mu-synthesis on the input uncertainty, no safety layer",
    "dsa_mu": "the paper's DSA-mu as we read it: mu with a safety signal input",
    "dsa_mu_literal": "DSA-mu at the paper's word, Algorithm 1 (an ablation)",
    "dsa_mu_task": "DSA-mu with a task-space performance weight (the strongest DSA-mu)",
    "dsa_mu_tv": "DSA-mu synthesized against the time-varying activation (constant-D bound)",
}
#: The unit of every knob.
KNOB_UNIT = "m"


def describe(name: str) -> str:
    """The one-line description of ``name`` (``REGIME/NAME``: the regime's own ``NAME``)."""
    base = name.rpartition("/")[2].partition("@")[0]
    return DESCRIPTIONS.get(base, "a stored LTI design (its sidecar NAME.json says how)")


def knob_text(controller: Controller) -> str:
    """``"knob d_m [m], default 0.01"``, or ``"no knob"`` for a controller without one."""
    knob = knob_name(controller)
    if knob is None:
        return "no knob"
    return f"knob {knob} [{KNOB_UNIT}], default {margin_of(controller):g}"


def catalog_line(name: str, controller: Controller | None, why_not: str = "") -> str:
    """``name``, what it is, its command level and its knob; ``why_not`` if it cannot be built."""
    if controller is None:
        return f"{name:17s} {describe(name)} (not available: {why_not})"
    return (f"{name:17s} {describe(name)}; {controller.command_level} level; "
            f"{knob_text(controller)}")
