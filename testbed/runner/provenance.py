"""What made a run: controller, knob, regime, robot, code version and seed, in every record.

Every run's metrics (``metrics.json``, each campaign row) carry :func:`provenance`'s keys
beside ``controller``, ``scenario`` and ``seed``:

- ``knob``: the name of the controller's safety knob (``h_act``, ``d_m``, ``m``;
  :mod:`controllers.knobs`), None for a controller without one;
- ``knob_m``: its value in the run [m], None without a knob;
- ``label``: ``NAME@knob`` (:func:`label`: ``mu_cbf@0.02``), or the name alone without a knob;
- ``regime``: the scenario's regime (:mod:`testbed.scenarios.regime`); ``design_regime``: the
  regime of the stored design the controller reads, None if it reads none;
- ``robot``: :data:`ROBOT`, the arm of ``assets/arm3/``;
- ``code_version``: the package version and the first 12 hex digits of the sha256 of the
  ``testbed`` and ``controllers`` sources (:func:`source_sha256`, the campaign pins' hash),
  hashed once per process; a campaign's rows carry the version of the process that stores
  them (:mod:`testbed.campaign.run`), one for the whole campaign.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
from pathlib import Path
from typing import Any

from controllers.base import Controller
from controllers.batched import BatchPolicy
from controllers.knobs import knob_name, margin_of
from controllers.regime_store import design_regime
from testbed.scenarios import Scenario
from testbed.scenarios.regime import regime_name

#: The robot every run of this testbed drives (the MJCF of ``assets/arm3/``).
ROBOT = "arm3"
#: The distribution name of the testbed (``pyproject.toml``).
PACKAGE = "dsamu-testbed"


def package_version() -> str:
    """Installed version of the testbed (``"unknown"`` when it is not installed)."""
    try:
        return importlib.metadata.version(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def source_sha256() -> str:
    """Hex sha256 of the ``testbed`` and ``controllers`` Python sources as they are now.

    Every ``.py`` file of both packages, each with its path relative to its package, in sorted
    order (the campaign pins' ``source_sha256``, :func:`testbed.campaign.pins.code_pin`).
    """
    import controllers

    digest = hashlib.sha256()
    roots = {"testbed": Path(__file__).resolve().parents[1],
             "controllers": Path(controllers.__file__).resolve().parent}
    for package, root in roots.items():
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{package}/{path.relative_to(root).as_posix()}\n".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``VERSION+SHA12`` of the code this process runs (hashed once per process)."""
    return f"{package_version()}+{source_sha256()[:12]}"


def label(name: str, knob_m: float | None) -> str:
    """``NAME@knob`` (``mu_cbf@0.02``, the knob in metres); ``name`` as given without a knob.

    A name that already ends in ``@M`` (asked for as ``NAME@M``) is returned as it is.
    """
    if knob_m is None or "@" in name:
        return name
    return f"{name}@{knob_m:g}"


def run_provenance(scenario: Scenario) -> dict[str, Any]:
    """What every run of ``scenario`` names, whoever commands it: regime, robot, code version."""
    return {"regime": regime_name(scenario), "robot": ROBOT, "code_version": code_version()}


def provenance(controller: Controller, scenario: Scenario) -> dict[str, Any]:
    """The provenance keys of a run of ``controller`` on ``scenario`` (module docstring)."""
    knob = knob_name(controller)
    value = margin_of(controller) if knob is not None else None
    return {"knob": knob, "knob_m": value, "label": label(controller.name, value),
            "design_regime": design_regime(controller), **run_provenance(scenario)}


def policy_provenance(policy: BatchPolicy, scenario: Scenario) -> dict[str, Any]:
    """:func:`provenance` of the controller ``policy`` was made from (its ``template``).

    Without one (commands from outside: the Gymnasium env) the label is the policy's name and
    there is no knob and no stored design.
    """
    if policy.template is not None:
        return provenance(policy.template, scenario)
    return {"knob": None, "knob_m": None, "label": policy.name, "design_regime": None,
            **run_provenance(scenario)}
