"""Controller names: every factory (baselines, cascades, MPC) and the synthesized LTI files.

The stored synthesis results are package data (``controllers/synthesized/``), found with
:mod:`importlib.resources`, so an installed package finds them too.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Callable
from pathlib import Path

from controllers.base import Controller
from controllers.baselines import ComputedTorque, StaticRepulsive, VelocityPD
from controllers.cbf import CBFFilter
from controllers.governor import ReferenceGovernor
from controllers.hocbf import HOCBFComputedTorque
from controllers.knobs import with_margin
from controllers.lti import LTIController
from controllers.lti_mat import load_mat
from controllers.lti_spec import load_lti
from controllers.mpc import MPC
from controllers.mpc_store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.mpc_task import DEFAULT_TASK_SCALE, DEFAULT_TASK_WEIGHT
from controllers.mpc_torque import TorqueMPC
from controllers.regime_store import (
    LEGACY_REGIME,
    STORED_BUILTINS,
    regime_controller,
    regime_dir,
    tag,
)
from controllers.torque_outer import lti_controller
from testbed.errors import ControllerError

#: Where synthesized controllers (NAME.npz + NAME.json) and the MPC model are looked up.
SYNTHESIZED_DIR = Path(str(importlib.resources.files("controllers") / "synthesized"))


def synthesized(name: str) -> LTIController:
    """The stored synthesized controller ``name`` (``SYNTHESIZED_DIR/NAME.npz``)."""
    path = SYNTHESIZED_DIR / f"{name}.npz"
    if not path.is_file():
        raise ControllerError(f"synthesized controller {str(path)!r} does not exist; run "
                              "`python -m testbed synthesize` first")
    return LTIController(load_lti(path))


def make_pd_cbf() -> CBFFilter:
    """``pd_cbf``: :class:`VelocityPD` behind the CBF filter (usable without synthesis)."""
    return CBFFilter(VelocityPD(), name="pd_cbf")


def make_mu_cbf() -> CBFFilter:
    """``mu_cbf``: the synthesized ``mu`` controller behind the CBF filter (the cascade)."""
    return CBFFilter(synthesized("mu"), name="mu_cbf")


def make_mu_cbf_aw() -> CBFFilter:
    """``mu_cbf_aw``: ``mu_cbf`` with model recovery anti-windup (the strongest cascade).

    The nominal sees the unconstrained plant, q - xi, and the filter steers the arm back onto
    it (:mod:`controllers.antiwindup`); ``mu_cbf`` stays the paper's cascade (the ablation).
    """
    return CBFFilter(synthesized("mu"), anti_windup="model_recovery", name="mu_cbf_aw")


def make_mu_cbf_bc() -> CBFFilter:
    """``mu_cbf_bc``: ``mu_cbf`` with back-calculation anti-windup (an ablation of ``mu_cbf_aw``).

    :meth:`controllers.lti.LTIController.back_calculate`: mu's state is conditioned on the
    filtered command (``mu_cbf_aw`` of this testbed's previous version).
    """
    return CBFFilter(synthesized("mu"), anti_windup="back_calculation", name="mu_cbf_bc")


def make_mu_proj() -> ReferenceGovernor:
    """``mu_proj``: ``mu`` on the reference projected onto {h_believed >= m}, CBF backstop.

    The backstop filter keeps h_believed >= 0 (d_m = 0); ``controllers/governor.py``.
    """
    return ReferenceGovernor(CBFFilter(synthesized("mu"), distance_margin=0.0, name="mu_cbf0"))


def make_mpc() -> MPC:
    """``mpc``: linear MPC on the outer-loop model identified at synthesis (joint-space cost)."""
    return MPC(load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE))


def make_mpc_task() -> MPC:
    """``mpc_task``: ``mpc`` with the position error weighted in task space.

    Q_k = w T_k^T T_k, T_k = diag(2, 2, 1) J_task(q_d,k) (``controllers/mpc_task.py``).
    """
    return MPC(load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE),
               q_weight=DEFAULT_TASK_WEIGHT, task_scale=DEFAULT_TASK_SCALE, name="mpc_task")


#: The regime ``mpc_torque`` is designed for, and its model file there (written by
#: ``testbed.design.torque_synthesis``; the name is ``ACCELERATION_MODEL_FILE`` there).
TORQUE_MPC_REGIME, ACCELERATION_MODEL = "paper_torque", "acceleration.model.npz"


def make_mpc_torque() -> Controller:
    """``mpc_torque``: MPC on the acceleration model a -> q of ``paper_torque``, torque out.

    tau = M0(q) a + c0(q, qdot) (``controllers/mpc_torque.py``); tagged with its regime, so it
    is refused in another one.
    """
    path = regime_dir(SYNTHESIZED_DIR, TORQUE_MPC_REGIME) / ACCELERATION_MODEL
    if not path.is_file():
        raise ControllerError(f"mpc_torque: acceleration model {str(path)!r} does not exist; "
                              f"run `python -m testbed synthesize --regime {TORQUE_MPC_REGIME}`")
    return tag(TorqueMPC(load_prediction_model(path)), TORQUE_MPC_REGIME)


BUILTIN: dict[str, Callable[[], Controller]] = {
    "pd": VelocityPD,
    "pd_repulsive": StaticRepulsive,
    "ctc": ComputedTorque,
    "ctc_hocbf": HOCBFComputedTorque,
    "mpc": make_mpc,
    "mpc_task": make_mpc_task,
    "mpc_torque": make_mpc_torque,
    "pd_cbf": make_pd_cbf,
    "mu_cbf": make_mu_cbf,
    "mu_cbf_aw": make_mu_cbf_aw,
    "mu_cbf_bc": make_mu_cbf_bc,
    "mu_proj": make_mu_proj,
}


def controller_names() -> list[str]:
    """Built-in names followed by the synthesized controllers present on disk."""
    found = sorted(
        p.stem for p in SYNTHESIZED_DIR.glob("*.npz")
        if "." not in p.stem and p.with_suffix(".json").is_file()  # not NAME.plant.npz
    )
    return list(BUILTIN) + [n for n in found if n not in BUILTIN]


def make_controller(name_or_path: str) -> Controller:
    """A fresh controller by registered name, or from a controller file path.

    ``NAME.npz`` (+ ``NAME.json``): our format; ``K.mat`` (+ ``K.toml``): a MATLAB state
    space (:mod:`controllers.lti_mat`). ``NAME@M``: that controller with its safety knob at M
    metres (:func:`controllers.knobs.with_margin`), e.g. ``mu_cbf@0.02``.
    """
    base, at, knob = name_or_path.rpartition("@")
    if at and base:
        try:
            margin = float(knob)
        except ValueError:
            raise ControllerError(f"controller {name_or_path!r}: after '@' comes the safety knob "
                                  f"in metres, e.g. mu_cbf@0.02, got {knob!r}") from None
        return with_margin(make_controller(base), margin)
    if name_or_path in BUILTIN:
        controller = BUILTIN[name_or_path]()
        return tag(controller, LEGACY_REGIME) if name_or_path in STORED_BUILTINS else controller
    if name_or_path.endswith((".npz", ".json")):
        return lti_controller(load_lti(name_or_path))  # an acceleration design: torque_outer
    if name_or_path.endswith(".mat"):
        return LTIController(load_mat(name_or_path))
    regime, sep, short = name_or_path.partition("/")
    if sep and (SYNTHESIZED_DIR / regime).is_dir():  # REGIME/NAME (controllers/regime_store.py)
        return regime_controller(SYNTHESIZED_DIR, regime, short)
    if not sep and (SYNTHESIZED_DIR / f"{name_or_path}.npz").is_file():
        return synthesized(name_or_path)
    raise ControllerError(
        f"unknown controller {name_or_path!r}; valid: {', '.join(controller_names())} "
        f"(or a path to NAME.npz or K.mat)"
    )
