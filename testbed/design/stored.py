"""What a design is and how it is stored: the shared context, the record, the files.

Both levels' syntheses (:mod:`testbed.design.velocity`, :mod:`testbed.design.torque`) start
from a :class:`DesignContext` and end in a :class:`Design`, written as ``NAME.npz`` +
``NAME.json`` (the controller, :class:`controllers.lti.spec.LTISpec`) and ``NAME.plant.npz``
(what it was certified on: enough to recompute mu independently); the sidecar's stamp holds the
sha256 of both ``.npz`` files, so a plant is read only beside the controller it belongs to.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.lti.spec import LTISpec, load_lti
from controllers.robust.errors import SynthesisError
from controllers.robust.structure.ucover import UcoverResult
from testbed.design.plants import BarrierLinearization, GeneralizedPlant
from testbed.errors import ControllerError
from testbed.scenarios import Scenario


@dataclass(frozen=True)
class DesignContext:
    """What every design starts from: the identified plant, its cover and the barrier."""

    scenario: Scenario
    plant_discrete: ct.StateSpace
    plant: ct.StateSpace
    cover: UcoverResult
    barrier: BarrierLinearization
    plant_hash: str

    @property
    def cover_weight(self) -> ct.TransferFunction:
        """W_I(s) as a transfer function."""
        return ct.ss2tf(self.cover.weight)


@dataclass
class Design:
    """A synthesized controller with the model it was certified on."""

    name: str
    generalized: GeneralizedPlant
    K: ct.StateSpace
    spec: LTISpec
    closed_loop: ct.StateSpace
    omega: np.ndarray
    synthesis: dict[str, Any]


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def analysis_file(directory: Path, name: str) -> Path:
    """Path of the stored analysis model ``NAME.plant.npz``."""
    return Path(directory) / f"{name}.plant.npz"


def save_design(design: Design, directory: str | Path) -> list[Path]:
    """Write NAME.npz + NAME.json (the controller) and NAME.plant.npz (what it was certified on).

    NAME.plant.npz holds the continuous generalized plant P (P_A..P_D), the continuous
    controller (K_A..K_D), the closed loop N = F_l(P, K) (N_A..N_D), the frequency grid, the BLK
    rows and the numbers of measurements and controls: enough to recompute mu independently.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {
        "omega": np.asarray(design.omega, dtype=float),
        "blk": np.asarray(design.generalized.blk, dtype=np.int64),
        "nmeas": np.asarray(design.generalized.nmeas, dtype=np.int64),
        "ncon": np.asarray(design.generalized.ncon, dtype=np.int64),
    }
    for prefix, sys in (("P", design.generalized.P), ("K", design.K), ("N", design.closed_loop)):
        for key in "ABCD":
            arrays[f"{prefix}_{key}"] = np.asarray(getattr(sys, key), dtype=float)
    plant = analysis_file(directory, design.name)
    np.savez(plant, **arrays)
    # the plant first, then the controller and its sidecar, stamped with both files' sha256: a
    # crash in between leaves a sidecar that refuses the new plant, never a silent mix
    npz, side = design.spec.save(directory / design.name, plant=True)
    return [npz, side, plant]


def load_analysis(directory: str | Path, name: str) -> dict[str, Any]:
    """Read NAME.plant.npz: systems ``P``, ``K``, ``N`` (control.StateSpace), ``omega``, ``blk``."""
    path = analysis_file(Path(directory), name)
    if not path.is_file():
        raise SynthesisError(f"analysis model {str(path)!r} does not exist; run synthesize")
    try:  # the stamp of NAME.json ties the plant to its controller: no swapped or edited file
        load_lti(Path(directory) / f"{name}.npz", plant=True)
    except ControllerError as exc:
        raise SynthesisError(str(exc)) from None
    with np.load(path, allow_pickle=False) as data:
        out: dict[str, Any] = {
            "omega": data["omega"], "blk": data["blk"].tolist(),
            "nmeas": int(data["nmeas"]), "ncon": int(data["ncon"]),
        }
        for prefix in ("P", "K", "N"):
            out[prefix] = ct.ss(*(data[f"{prefix}_{k}"] for k in "ABCD"))
    return out
