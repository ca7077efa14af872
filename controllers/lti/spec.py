"""Discrete LTI controllers stored as data: :class:`LTISpec`, its files and their checks.

A controller file is ``NAME.npz`` holding ``A, B, C, D`` and ``dt`` plus ``NAME.json``, the
sidecar (schema below). The executor is :class:`controllers.lti.executor.LTIController`.

Sidecar schema (version 1)::

    {
      "schema_version": 1,
      "name": "dsa_mu",                      # controller name
      "command_level": "velocity",           # or "torque"
      "dt": 0.001,                           # control period [s]
      "inputs": ["tracking_error", ...],     # measurement groups, in order (see MEASUREMENTS)
      "input_names": [...], "input_units": [...],     # one per input signal
      "output_names": [...], "output_units": [...],   # one per command
      "input_params": {"safety_signal": {"activation_m": 0.05}},  # parameters of groups
      "feedforward": "reference_velocity",   # optional group added to the output, or null
      "plant_hash": "sha256:...",            # hash of the design plant, or null
      "regime": "paper",                     # optional: the regime it was designed for
                                             # (docs/regimes.md; absent: "paper")
      "synthesis": {...},                    # free-form: weights, D-K history, gamma, mu
      "integrity": {"npz_sha256": "...",     # the stamp (controllers/lti/sidecar.py): sha256
                    "plant_npz_sha256": "...",  # of NAME.npz, NAME.plant.npz (or null) and
                    "sidecar_sha256": "..."}    # of this file's other content
    }

Every field is checked (type, range; ``activation_m`` as the safety knob h_act), and a design
loads only when its stamp matches its files: :func:`stamp_sidecar` (``python -m testbed stamp``)
writes it, and :meth:`LTISpec.save` does on every save.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.lti.sidecar import (
    SCHEMA_VERSION,
    check_derived,
    check_input_params,
    plant_file,
    read_sidecar,
    stamped,
    verify_stamp,
    write_sidecar,
)
from controllers.measurements import MEASUREMENTS
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError

__all__ = ["MAX_SPECTRAL_RADIUS", "SCHEMA_VERSION", "LTISpec", "controller_files", "load_lti",
           "plant_file", "stamp_sidecar"]
#: Largest accepted spectral radius of A: integrators (|z| = 1) are allowed, growth is not.
MAX_SPECTRAL_RADIUS = 1.0 + 1e-9

@dataclass(frozen=True)
class LTISpec:
    """A validated discrete-time controller: matrices plus the sidecar metadata."""

    A: Array
    B: Array
    C: Array
    D: Array
    dt: float
    name: str
    command_level: CommandLevel
    inputs: tuple[str, ...]
    feedforward: str | None = None
    input_params: dict[str, dict[str, float]] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ControllerError(f"controller name must be a non-empty string, got {self.name!r}")
        if self.feedforward is not None and (not isinstance(self.feedforward, str)
                                             or not self.feedforward):
            raise ControllerError(f"{self.name}: feedforward must be a measurement group name or "
                                  f"None, got {self.feedforward!r}")
        regime = self.metadata.get("regime")
        if regime is not None and (not isinstance(regime, str) or not regime):
            raise ControllerError(f"{self.name}: regime must be a regime name, got {regime!r}")
        mats = {k: np.array(getattr(self, k), dtype=float) for k in "ABCD"}
        n = mats["A"].shape[0] if mats["A"].ndim == 2 else -1
        if mats["A"].shape != (n, n):
            raise ControllerError(f"{self.name}: A must be square, got shape {mats['A'].shape}")
        if self.command_level not in ("velocity", "torque"):
            raise ControllerError(
                f"{self.name}: command_level must be 'velocity' or 'torque', "
                f"got {self.command_level!r}"
            )
        unknown = [g for g in (*self.inputs, self.feedforward) if g and g not in MEASUREMENTS]
        if unknown:
            raise ControllerError(
                f"{self.name}: unknown measurement group(s) {unknown}; "
                f"valid: {sorted(MEASUREMENTS)}"
            )
        params = check_input_params(self.input_params,
                                    {g: m.params for g, m in MEASUREMENTS.items()}, self.name)
        object.__setattr__(self, "input_params", params)
        for group in self.inputs:
            missing = [k for k in MEASUREMENTS[group].params
                       if k not in self.input_params.get(group, {})]
            if missing:
                raise ControllerError(
                    f"{self.name}: input group {group!r} needs input_params {missing}"
                )
        p = sum(MEASUREMENTS[g].size for g in self.inputs)
        expected = {"B": (n, p), "C": (3, n), "D": (3, p)}
        for key, shape in expected.items():
            if mats[key].shape != shape:
                raise ControllerError(
                    f"{self.name}: {key} must have shape {shape} for {n} states, inputs "
                    f"{list(self.inputs)} ({p} signals) and 3 commands; got {mats[key].shape}"
                )
        if self.feedforward and MEASUREMENTS[self.feedforward].size != 3:
            raise ControllerError(f"{self.name}: feedforward group must have 3 signals")
        for key, mat in mats.items():
            if not np.all(np.isfinite(mat)):
                raise ControllerError(f"{self.name}: {key} contains NaN or inf")
            mat.setflags(write=False)
            object.__setattr__(self, key, mat)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ControllerError(f"{self.name}: dt must be a positive period [s], got {self.dt!r}")
        radius = self.spectral_radius
        if radius > MAX_SPECTRAL_RADIUS:
            raise ControllerError(
                f"{self.name}: controller is unstable, spectral radius of A is {radius:.6g} "
                f"(must be <= 1)"
            )

    @property
    def order(self) -> int:
        """Number of controller states."""
        return int(self.A.shape[0])

    @property
    def spectral_radius(self) -> float:
        """Max |eig(A)| (0 for a static gain)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.order else 0.0

    def sidecar(self) -> dict[str, Any]:
        """The JSON sidecar for this spec."""
        names = [f"{g}[{i}]" for g in self.inputs for i in range(MEASUREMENTS[g].size)]
        units = [MEASUREMENTS[g].units for g in self.inputs for _ in range(MEASUREMENTS[g].size)]
        out_units = "rad/s" if self.command_level == "velocity" else "N m"
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "command_level": self.command_level,
            "dt": self.dt,
            "inputs": list(self.inputs),
            "input_names": names,
            "input_units": units,
            "output_names": [f"u[{i}]" for i in range(3)],
            "output_units": [out_units] * 3,
            "feedforward": self.feedforward,
            "input_params": self.input_params,
            "plant_hash": self.metadata.get("plant_hash"),
            **({"regime": self.metadata["regime"]} if self.metadata.get("regime") else {}),
            "synthesis": self.metadata.get("synthesis", {}),
        }

    def save(self, path: str | Path, *, plant: bool = False) -> tuple[Path, Path]:
        """Write ``path.npz`` and ``path.json``, stamped; returns both paths.

        ``plant``: the design's ``path.plant.npz`` is already written and enters the stamp
        (:func:`testbed.design.stored.save_design`); otherwise the design has none.
        """
        npz, side = controller_files(path)
        npz.parent.mkdir(parents=True, exist_ok=True)
        np.savez(npz, A=self.A, B=self.B, C=self.C, D=self.D, dt=np.float64(self.dt))
        meta = json.loads(json.dumps(self.sidecar(), default=float))  # as a reader sees it
        write_sidecar(side, stamped(meta, npz, plant_file(npz) if plant else None))
        return npz, side


def controller_files(path: str | Path) -> tuple[Path, Path]:
    """``(NAME.npz, NAME.json)`` for ``NAME``, ``NAME.npz`` or ``NAME.json`` (dots in NAME kept)."""
    path = Path(path)
    stem = path.name[: -len(path.suffix)] if path.suffix in (".npz", ".json") else path.name
    return path.with_name(stem + ".npz"), path.with_name(stem + ".json")


def _read_arrays(npz: Path) -> dict[str, Array]:
    """A, B, C, D and dt from the .npz (no pickles), as float arrays."""
    try:
        with np.load(npz, allow_pickle=False) as arrays:
            missing = [k for k in ("A", "B", "C", "D", "dt") if k not in arrays.files]
            if missing:
                raise ControllerError(f"{npz}: missing arrays {missing}; has {arrays.files}")
            mats = {k: np.array(arrays[k], dtype=float) for k in ("A", "B", "C", "D", "dt")}
    except ControllerError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        reason = str(exc) or type(exc).__name__
        raise ControllerError(f"{npz}: not a readable .npz of numeric arrays ({reason})") from None
    if mats["dt"].size != 1:
        raise ControllerError(f"{npz}: dt must be one number [s], got shape {mats['dt'].shape}")
    return mats


def load_lti(path: str | Path, *, verify: bool = True, plant: bool = False) -> LTISpec:
    """Load and check ``NAME.npz`` + ``NAME.json`` (either path may be given).

    ``verify=False`` skips the stamp (only :func:`stamp_sidecar` does, before stamping);
    ``plant=True`` also checks ``NAME.plant.npz`` against it (what reads the plant does; the
    controller itself never reads it, so a copied ``NAME.npz`` + ``NAME.json`` loads alone).

    Raises
    ------
    ControllerError
        On a missing file, a wrong schema, a field of the wrong type or out of range, shapes
        that do not fit the inputs, non-finite entries, a dt that disagrees between files, an
        unstable A, or (``verify``) a sidecar without its stamp, changed since, or whose
        ``.npz`` (with ``plant``: ``.plant.npz``) is not the stamped one.

    """
    npz, side = controller_files(path)
    base = npz.with_name(npz.name[: -len(".npz")])
    for file in (npz, side):
        if not file.is_file():
            raise ControllerError(f"controller file {str(file)!r} does not exist")
    meta = read_sidecar(side)
    mats = _read_arrays(npz)
    dt = float(mats["dt"])
    if not np.isclose(dt, float(meta["dt"]), rtol=0, atol=1e-12):
        raise ControllerError(f"{base}: dt {dt} in .npz disagrees with {meta['dt']} in sidecar")
    try:
        spec = LTISpec(
            A=mats["A"], B=mats["B"], C=mats["C"], D=mats["D"], dt=dt, name=str(meta["name"]),
            command_level=meta["command_level"], inputs=tuple(meta["inputs"]),
            feedforward=meta.get("feedforward"),
            input_params=dict(meta.get("input_params") or {}),
            metadata={"plant_hash": meta.get("plant_hash"),
                      "synthesis": meta.get("synthesis", {}),
                      **({"regime": str(meta["regime"])} if meta.get("regime") else {})},
        )
    except ControllerError as exc:
        raise ControllerError(f"{side}: {exc}") from None
    check_derived(side, meta, spec.sidecar())
    if verify:
        verify_stamp(side, npz, meta, plant=plant)
    return spec


def stamp_sidecar(path: str | Path) -> Path:
    """Stamp a design's sidecar with the sha256 of its files (and its own); returns the sidecar.

    The design is loaded and checked first, so only a valid design is stamped; its
    ``NAME.plant.npz`` enters the stamp when it exists. For a sidecar that predates stamps, or
    one edited on purpose: stamping says "these files belong together".

    Raises
    ------
    ControllerError
        Any check of :func:`load_lti` but the stamp itself.

    """
    npz, side = controller_files(path)
    load_lti(npz, verify=False)
    meta = read_sidecar(side)
    plant = plant_file(npz)
    write_sidecar(side, stamped(meta, npz, plant if plant.is_file() else None))
    return side
