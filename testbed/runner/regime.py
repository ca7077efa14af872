"""A stored design meets a scenario: pick the scenario's regime's own, refuse another regime's.

A design is valid in the regime it was designed for (docs/regimes.md). The command line
(``run``, ``compare``, ``montecarlo``, ``sweep``) first resolves each bare name to the
scenario's regime's own controller where one is stored (:func:`in_regime`: ``mu`` in
``paper_soft`` is ``paper_soft/mu``), then refuses any controller designed for another regime
(:func:`check_regimes`) unless forced. A controller that reads no stored design (PD, CTC) has no
regime and runs anywhere at its own command level; at the torque level a velocity-level
controller cannot run at all (the servos are off), forced or not.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from controllers.base import Controller
from controllers.regime_store import design_regime, has_regime_controller
from controllers.registry import SYNTHESIZED_DIR, controller_names, make_controller
from testbed.errors import ControllerError
from testbed.scenarios import Scenario
from testbed.scenarios.regime import regime_name


def in_regime(name: str, scenario: Scenario) -> str:
    """``REGIME/NAME`` if the scenario's regime stores its own ``name``, else ``name``.

    Paths (``.npz``, ``.mat``), qualified names and the built-ins that read no stored design
    are returned as they are.
    """
    if "/" in name or name.endswith((".npz", ".json", ".mat")):
        return name
    regime = regime_name(scenario)
    if has_regime_controller(SYNTHESIZED_DIR, regime, name):
        return f"{regime}/{name}"
    return name


def resolve_names(names: Iterable[str], scenario: Scenario) -> list[str]:
    """:func:`in_regime` of every name."""
    return [in_regime(n, scenario) for n in names]


def regime_mismatch(scenario: Scenario, name: str, controller: Controller) -> str | None:
    """Why ``controller`` (called ``name``) does not belong in ``scenario``; None if it does."""
    have = design_regime(controller)
    want = regime_name(scenario)
    if have is None or have == want:
        return None
    own = own_design(name, scenario)
    if own is not None:
        fix = (f"the scenario's regime has its own {own!r}: pass --controllers {own} (the bare "
               f"name picks it)")
    else:
        hint = (f"`python -m testbed synthesize --regime {want}`" if want.startswith("paper")
                else f"`python -m testbed synthesize --scenario {scenario.name}`")
        fix = f"synthesize that regime's designs with {hint}"
    return (f"controller {name!r} was designed for regime {have!r}, scenario {scenario.name!r} "
            f"is in regime {want!r} (actuation.level {scenario.actuation.level}, "
            f"actuation.kv_scale {scenario.actuation.kv_scale:g}, path.period_s "
            f"{scenario.path.period_s:g}); {fix}, or pass --force to run it anyway")


def own_design(name: str, scenario: Scenario) -> str | None:
    """The bare name that runs the scenario's regime's own design of ``name``, if one is stored.

    ``paper_soft/mu`` in ``paper`` -> ``mu`` (the default regime's stored ``mu``); None when
    the name has no ``REGIME/`` prefix or the scenario's regime stores no design of it.
    """
    base, at, knob = name.partition("@")
    _, sep, short = base.partition("/")
    if not sep or not short or base.endswith((".npz", ".json", ".mat")):
        return None
    bare = short + at + knob
    try:
        controller = make_controller(in_regime(bare, scenario))
    except ControllerError:
        return None
    return bare if design_regime(controller) == regime_name(scenario) else None


def check_regimes(scenario: Scenario, controllers: Mapping[str, Controller], *,
                  force: bool = False) -> list[str]:
    """Refuse controllers of another regime (ControllerError) unless ``force``.

    Returns the mismatches that ``force`` let through (one line each), for the caller to print.
    A velocity-level controller at the torque level is refused even when forced.
    """
    notes = []
    for name, controller in controllers.items():
        if scenario.actuation.level == "torque" and controller.command_level != "torque":
            raise ControllerError(
                f"scenario {scenario.name!r} is at the torque level: controller {name!r} "
                f"commands {controller.command_level!r} and cannot run there (the servos are "
                "off); use a torque-level design (docs/regimes.md)")
        why = regime_mismatch(scenario, name, controller)
        if why is not None and not force:
            raise ControllerError(why)
        if why is not None:
            notes.append(f"--force: {why.split('; ')[0]}")
    return notes



def regime_gate(scenario: Scenario, names: Iterable[str], *,
                force: bool = False) -> tuple[list[str], list[str]]:
    """Resolve ``names`` (:func:`in_regime`), build each and :func:`check_regimes` them.

    Returns the resolved names and the notes of the mismatches ``force`` let through.
    """
    resolved = resolve_names([n.strip() for n in names if n.strip()], scenario)
    built = {n: make_controller(n) for n in resolved}
    return resolved, check_regimes(scenario, built, force=force)


def runnable_names(scenario: Scenario) -> tuple[list[str], list[str]]:
    """``all``: every registered controller that runs in ``scenario``, resolved; and the skipped.

    A controller is skipped (with its reason, one line each) if it cannot be built (a stored
    design or model not synthesized), commands the velocity servos at the torque level, or was
    designed for another regime (``mpc_torque`` in ``paper``).
    """
    keep, skipped = [], []
    for name in resolve_names(controller_names(), scenario):
        try:
            controller = make_controller(name)
        except ControllerError as exc:
            skipped.append(f"{name}: {str(exc).splitlines()[0]}")
            continue
        if scenario.actuation.level == "torque" and controller.command_level != "torque":
            skipped.append(f"{name}: commands {controller.command_level!r}, the scenario is at "
                           "the torque level")
        elif (why := regime_mismatch(scenario, name, controller)) is not None:
            skipped.append(f"{name}: {why.split(';')[0]}")
        else:
            keep.append(name)
    return keep, skipped
