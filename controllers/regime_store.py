"""Stored controllers per regime: ``controllers/synthesized/<regime>/`` and the design regime tag.

A stored design is valid in the regime it was designed for (docs/regimes.md): the default
regime's designs (``paper``) live in ``controllers/synthesized/`` itself, every other regime's in
``controllers/synthesized/<regime>/``, with the same file kinds (``NAME.npz`` + ``NAME.json``,
``NAME.plant.npz``, the MPC's ``outer_loop.model.npz``). A controller built from stored data
carries its regime: an LTI design reads it from its sidecar (``"regime"``; a sidecar written
before regimes existed records none and means :data:`LEGACY_REGIME`), a cascade or an MPC built
here is tagged with :func:`tag`. Controllers that read no stored design (PD, CTC, PD + CBF) have
none and run in any regime at their own command level. A torque-level (acceleration) design
runs through the nominal inverse dynamics (:mod:`controllers.lti.inverse_dynamics`).

The functions take the root folder (``controllers.registry.SYNTHESIZED_DIR``) as an argument, so
this module does not import the registry (the registry imports it).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path

from controllers.base import Controller
from controllers.lti.executor import LTIController
from controllers.lti.inverse_dynamics import lti_controller
from controllers.lti.spec import LTISpec, load_lti
from controllers.mpc.controller import MPC
from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.safety.antiwindup import AntiWindup
from controllers.safety.cbf.filter import CBFFilter
from testbed.errors import ControllerError

#: The regime of a stored controller that records none (the paper's: the only one before).
LEGACY_REGIME = "paper"
#: The attribute a built controller's regime is kept in.
REGIME_ATTR = "design_regime"
#: Built-in names that read the default regime's stored results (MPC model, the mu design).
STORED_BUILTINS = frozenset({"mpc", "mpc_task", "mu_cbf", "mu_cbf_aw", "mu_cbf_bc", "mu_proj"})


def tag(controller: Controller, regime: str) -> Controller:
    """``controller`` marked as designed for ``regime`` (returned for chaining)."""
    setattr(controller, REGIME_ATTR, regime)
    return controller


def design_regime(controller: Controller) -> str | None:
    """The regime ``controller`` was designed for; None if it reads no stored design."""
    tagged = getattr(controller, REGIME_ATTR, None)
    if tagged is not None:
        return str(tagged)
    spec = getattr(controller, "spec", None)
    if isinstance(spec, LTISpec):
        return str(spec.metadata.get("regime") or LEGACY_REGIME)
    return None


def regime_dir(root: Path, regime: str) -> Path:
    """Where ``regime``'s controllers are stored (``root`` itself for :data:`LEGACY_REGIME`)."""
    return root if regime == LEGACY_REGIME else root / regime


def _designs(directory: Path) -> list[str]:
    """The stored LTI designs of a folder (``NAME.npz`` with ``NAME.json``, not NAME.plant)."""
    return sorted(p.stem for p in directory.glob("*.npz")
                  if "." not in p.stem and p.with_suffix(".json").is_file())


def _load(path: Path) -> LTISpec:
    """The stored design ``path`` (stamp checked), refused if its sidecar names another design."""
    spec = load_lti(path)
    if spec.name != path.stem:
        raise ControllerError(f"{path}: the stored design {path.stem!r} holds the design named "
                              f"{spec.name!r} (files renamed or swapped); restore them or "
                              f"re-synthesize")
    return spec


def _lti(path: Path) -> Controller:
    return lti_controller(_load(path))


def _mpc(path: Path) -> MPC:
    return MPC(load_prediction_model(path))


def _mu_cbf(path: Path, anti_windup: AntiWindup, name: str) -> CBFFilter:
    return CBFFilter(LTIController(_load(path)), anti_windup=anti_windup, name=name)


def _velocity_level(side: Path) -> bool:
    """Whether the sidecar ``side`` is of a velocity-level design (the CBF cascade needs one)."""
    try:
        return bool(json.loads(side.read_text(encoding="utf-8")).get("command_level")
                    == "velocity")
    except (OSError, ValueError):
        return False


def _makers(directory: Path) -> dict[str, Callable[[], Controller]]:
    """Every controller one regime folder can build, by its short name."""
    makers: dict[str, Callable[[], Controller]] = {
        name: functools.partial(_lti, directory / f"{name}.npz") for name in _designs(directory)}
    if (directory / PREDICTION_MODEL_FILE).is_file():
        makers["mpc"] = functools.partial(_mpc, directory / PREDICTION_MODEL_FILE)
    if "mu" in makers and _velocity_level(directory / "mu.json"):
        schemes: tuple[tuple[str, AntiWindup], ...] = (
            ("mu_cbf", "none"), ("mu_cbf_aw", "model_recovery"),
            ("mu_cbf_bc", "back_calculation"))
        for name, aw in schemes:
            makers[name] = functools.partial(_mu_cbf, directory / "mu.npz", aw, name)
    return makers


def regimes(root: Path) -> list[str]:
    """The regimes with a folder of stored controllers under ``root``."""
    return sorted(p.name for p in root.iterdir() if p.is_dir() and _makers(p))


def regime_names(root: Path) -> list[str]:
    """``REGIME/NAME`` of every controller stored for a non-default regime."""
    return [f"{r}/{n}" for r in regimes(root) for n in _makers(root / r)]


def has_regime_controller(root: Path, regime: str, name: str) -> bool:
    """Whether ``regime`` (not the default) has its own ``name``."""
    directory = regime_dir(root, regime)
    return directory != root and directory.is_dir() and name in _makers(directory)


def check_regime_name(root: Path, regime: str, name: str) -> Callable[[], Controller]:
    """The maker of ``REGIME/NAME`` under ``root/regime`` (sidecars read, no matrices loaded).

    Raises
    ------
    ControllerError
        If the regime's folder has no controller ``name``, with the valid names.

    """
    directory = root / regime
    makers = _makers(directory) if directory.is_dir() else {}
    if name not in makers:
        valid = ", ".join(f"{regime}/{n}" for n in makers) or "none (run synthesize --regime)"
        raise ControllerError(f"regime {regime!r} has no stored controller {name!r} under "
                              f"{directory}; valid: {valid}")
    return makers[name]


def regime_controller(root: Path, regime: str, name: str) -> Controller:
    """``REGIME/NAME``: controller ``name`` built from ``root/regime``, tagged with the regime."""
    return tag(check_regime_name(root, regime, name)(), regime)
