"""Controller names: every factory (baselines, cascades, MPC) and the synthesized LTI files.

A name is resolved once (:func:`resolve_controller`): the name is checked against what exists,
by file presence only (no file is read), and comes back as a factory of fresh controllers;
:func:`make_controller` is that factory called once. The stored synthesis results are package
data (``controllers/synthesized/``), found with :mod:`importlib.resources`, so an installed
package finds them too.
"""

from __future__ import annotations

import functools
import importlib.resources
from collections.abc import Callable
from pathlib import Path

from controllers.base import Controller
from controllers.baselines import ComputedTorque, StaticRepulsive, VelocityPD
from controllers.knobs import parse_margin, with_margin
from controllers.lti.executor import LTIController
from controllers.lti.inverse_dynamics import lti_controller
from controllers.lti.matlab import load_mat
from controllers.lti.spec import load_lti
from controllers.mpc.controller import MPC
from controllers.mpc.store import (
    ACCELERATION_MODEL_FILE,
    PREDICTION_MODEL_FILE,
    load_prediction_model,
)
from controllers.mpc.task import DEFAULT_TASK_SCALE, DEFAULT_TASK_WEIGHT
from controllers.mpc.torque import TorqueMPC
from controllers.regime_store import (
    LEGACY_REGIME,
    STORED_BUILTINS,
    check_regime_name,
    regime_controller,
    regime_dir,
    tag,
)
from controllers.safety.cbf.filter import CBFFilter
from controllers.safety.governor import ReferenceGovernor
from controllers.safety.hocbf import HOCBFComputedTorque
from testbed.errors import ControllerError, TestbedError

#: Where synthesized controllers (NAME.npz + NAME.json) and the MPC model are looked up.
SYNTHESIZED_DIR = Path(str(importlib.resources.files("controllers") / "synthesized"))


def synthesized(name: str) -> LTIController:
    """The stored synthesized controller ``name`` (``SYNTHESIZED_DIR/NAME.npz``)."""
    path = SYNTHESIZED_DIR / f"{name}.npz"
    if not path.is_file():
        raise ControllerError(f"synthesized controller {str(path)!r} does not exist; run "
                              "`python -m testbed synthesize` first")
    return checked_name(LTIController(load_lti(path)), name, path)


def checked_name(controller: LTIController, name: str, path: Path) -> LTIController:
    """``controller`` if its sidecar names it ``name``; a design stored under another name is not.

    Two designs' files swapped in pairs (``mu.*`` and ``hinf.*``) are refused here.
    """
    if controller.spec.name != name:
        raise ControllerError(f"{path}: the stored design {name!r} holds the design named "
                              f"{controller.spec.name!r} (files renamed or swapped); restore "
                              f"them or re-synthesize")
    return controller


def make_pd_cbf() -> CBFFilter:
    """``pd_cbf``: :class:`VelocityPD` behind the CBF filter (usable without synthesis)."""
    return CBFFilter(VelocityPD(), name="pd_cbf")


def make_mu_cbf() -> CBFFilter:
    """``mu_cbf``: the synthesized ``mu`` controller behind the CBF filter (the cascade)."""
    return CBFFilter(synthesized("mu"), name="mu_cbf")


def make_mu_cbf_aw() -> CBFFilter:
    """``mu_cbf_aw``: ``mu_cbf`` with model recovery anti-windup (the strongest cascade).

    The nominal sees the unconstrained plant, q - xi, and the filter steers the arm back onto
    it (:mod:`controllers.safety.antiwindup`); ``mu_cbf`` stays the paper's cascade (the ablation).
    """
    return CBFFilter(synthesized("mu"), anti_windup="model_recovery", name="mu_cbf_aw")


def make_mu_cbf_bc() -> CBFFilter:
    """``mu_cbf_bc``: ``mu_cbf`` with back-calculation anti-windup (an ablation of ``mu_cbf_aw``).

    :meth:`controllers.lti.executor.LTIController.back_calculate`: mu's state is conditioned on the
    filtered command (``mu_cbf_aw`` of this testbed's previous version).
    """
    return CBFFilter(synthesized("mu"), anti_windup="back_calculation", name="mu_cbf_bc")


def make_mu_proj() -> ReferenceGovernor:
    """``mu_proj``: ``mu`` on the reference projected onto {h_believed >= m}, CBF backstop.

    The backstop filter keeps h_believed >= 0 (d_m = 0); ``controllers/safety/governor.py``.
    """
    return ReferenceGovernor(CBFFilter(synthesized("mu"), distance_margin=0.0, name="mu_cbf0"))


def make_mpc() -> MPC:
    """``mpc``: linear MPC on the outer-loop model identified at synthesis (joint-space cost)."""
    return MPC(load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE))


def make_mpc_task() -> MPC:
    """``mpc_task``: ``mpc`` with the position error weighted in task space.

    Q_k = w T_k^T T_k, T_k = diag(2, 2, 1) J_task(q_d,k) (``controllers/mpc/task.py``).
    """
    return MPC(load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE),
               q_weight=DEFAULT_TASK_WEIGHT, task_scale=DEFAULT_TASK_SCALE, name="mpc_task")


#: The regime ``mpc_torque`` is designed for (its model file there: ``ACCELERATION_MODEL_FILE``).
TORQUE_MPC_REGIME = "paper_torque"


def make_mpc_torque() -> Controller:
    """``mpc_torque``: MPC on the acceleration model a -> q of ``paper_torque``, torque out.

    tau = M0(q) a + c0(q, qdot) (``controllers/mpc/torque.py``); tagged with its regime, so it
    is refused in another one.
    """
    path = regime_dir(SYNTHESIZED_DIR, TORQUE_MPC_REGIME) / ACCELERATION_MODEL_FILE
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


#: The stored files each built-in needs, relative to ``SYNTHESIZED_DIR`` (checked by presence).
_BUILTIN_FILES: dict[str, tuple[str, ...]] = {
    "mpc": (PREDICTION_MODEL_FILE,),
    "mpc_task": (PREDICTION_MODEL_FILE,),
    "mpc_torque": (f"{TORQUE_MPC_REGIME}/{ACCELERATION_MODEL_FILE}",),
    "mu_cbf": ("mu.npz",),
    "mu_cbf_aw": ("mu.npz",),
    "mu_cbf_bc": ("mu.npz",),
    "mu_proj": ("mu.npz",),
}

Factory = Callable[[], Controller]


def _builtin(name: str) -> Controller:
    controller = BUILTIN[name]()
    return tag(controller, LEGACY_REGIME) if name in STORED_BUILTINS else controller


def _with_knob(factory: Factory, margin: float) -> Controller:
    return with_margin(factory(), margin)


def resolve_controller(name_or_path: str) -> Factory:
    """The factory of fresh controllers that ``name_or_path`` names, checked without reading.

    Parameters
    ----------
    name_or_path : str
        A registered name (:func:`controller_names`), ``REGIME/NAME`` (a regime's own design,
        ``controllers/regime_store.py``), a file (``NAME.npz`` + ``NAME.json``: our format;
        ``K.mat`` + ``K.toml``: a MATLAB state space, :mod:`controllers.lti.matlab`), or any of
        these as ``NAME@M``: the safety knob at M metres (:func:`controllers.knobs.with_margin`).

    Returns
    -------
    Callable[[], Controller]
        Each call builds a fresh controller (files are read then, and checked there).

    Raises
    ------
    ControllerError
        For an unknown name, a missing file, a built-in whose stored files are missing, or a
        knob that breaks :func:`controllers.knobs.check_margin` (the controller's own rule,
        ``h_act`` > 0, applies when it is built; :func:`check_knob` applies it up front).

    """
    base, at, knob = name_or_path.rpartition("@")
    if at and base:
        margin = _knob_value(name_or_path, knob)
        return functools.partial(_with_knob, resolve_controller(base), margin)
    if name_or_path in BUILTIN:
        missing = [f for f in _BUILTIN_FILES.get(name_or_path, ())
                   if not (SYNTHESIZED_DIR / f).is_file()]
        if missing:
            regime = missing[0].partition("/")[0] if "/" in missing[0] else None
            fix = f"synthesize --regime {regime}" if regime else "synthesize"
            raise ControllerError(f"{name_or_path} needs the stored {', '.join(missing)} under "
                                  f"{SYNTHESIZED_DIR}; run `python -m testbed {fix}`")
        return functools.partial(_builtin, name_or_path)
    if name_or_path.endswith((".npz", ".json", ".mat")):
        if not Path(name_or_path).is_file():
            raise ControllerError(f"controller file {name_or_path!r} does not exist")
        if name_or_path.endswith(".mat"):
            return lambda: LTIController(load_mat(name_or_path))
        return lambda: lti_controller(load_lti(name_or_path))  # an acceleration design too
    regime, sep, short = name_or_path.partition("/")
    if sep and (SYNTHESIZED_DIR / regime).is_dir():  # REGIME/NAME (controllers/regime_store.py)
        check_regime_name(SYNTHESIZED_DIR, regime, short)
        return functools.partial(regime_controller, SYNTHESIZED_DIR, regime, short)
    if not sep and (SYNTHESIZED_DIR / f"{name_or_path}.npz").is_file():
        return functools.partial(synthesized, name_or_path)
    raise ControllerError(
        f"unknown controller {name_or_path!r}; valid: {', '.join(controller_names())} "
        f"(or a path to NAME.npz or K.mat)"
    )


def _knob_value(name_or_path: str, knob: str) -> float:
    """The M of ``NAME@M`` by the knobs' one rule (:func:`controllers.knobs.check_margin`)."""
    try:
        return parse_margin(knob, f"controller {name_or_path!r}")
    except ControllerError as exc:
        raise ControllerError(f"{exc}: after '@' comes the safety knob in metres, e.g. "
                              f"mu_cbf@0.02") from None


def check_knob(name_or_path: str) -> None:
    """Refuse a ``NAME@M`` whose controller has no knob or whose knob refuses M, up front.

    :func:`resolve_controller` checks M without reading a file; this builds the controller once
    to apply its own knob's rule (``h_act`` > 0), so ``montecarlo``, ``falsify`` and
    ``frontier`` refuse the value before any run instead of storing every run as failed. A
    controller that cannot be built at all is left to fail where it runs (its runs say why).

    Raises
    ------
    ControllerError
        For an unknown name, a bad M, or a controller without a knob.

    """
    base, at, knob = name_or_path.rpartition("@")
    if not (at and base):
        resolve_controller(name_or_path)
        return
    margin = _knob_value(name_or_path, knob)
    factory = resolve_controller(base)
    try:
        controller = factory()
    except (TestbedError, OSError):
        return
    with_margin(controller, margin)


def make_controller(name_or_path: str) -> Controller:
    """A fresh controller by registered name or file: :func:`resolve_controller`, built once."""
    return resolve_controller(name_or_path)()
