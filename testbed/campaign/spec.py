"""What a campaign is: its spec, its chunks and the names of its files.

A campaign is (scenario, controllers, runs, campaign seed, chunk size), written to
``DIR/campaign.json`` with the pins of its inputs (:mod:`testbed.campaign.pins`) and the
checksum of every stored chunk (:mod:`testbed.campaign.manifest`). Run i of every controller
uses the integer seed derived from child i of ``SeedSequence(seed).spawn(runs)``, so all
controllers see the same realizations. Runs are grouped in fixed chunks (runs [j K, (j + 1) K)
of one controller); a chunk is the unit of work and of storage (:mod:`testbed.campaign.store`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.errors import CampaignError, ResultsFileError
from testbed.scenarios import Scenario

#: Version of the manifest and of the metadata stored in every results file.
SCHEMA_VERSION = 2
#: System-steps (1 ms control periods of one run) per chunk when the chunk size is not given:
#: about 1-2 s of a vectorized lockstep chunk on one core, so progress moves every few seconds
#: and an interrupt loses little.
DEFAULT_CHUNK_STEPS = 100_000
#: Largest automatic chunk size (the lockstep batch gains nothing beyond it).
DEFAULT_CHUNK_SIZE = 200
#: Most runs of one campaign: a million 7 s runs are about two weeks on 2 cores, and the
#: seeds alone of 1e12 would not fit in memory.
MAX_RUNS = 1_000_000
#: Most system-steps (1 ms periods) in one chunk: a chunk is one lockstep batch held in
#: memory with its logs (about 0.3 kB per run and step), so 4e6 is about 1.2 GB.
MAX_CHUNK_STEPS = 4_000_000
#: File name of the manifest inside the campaign directory.
MANIFEST = "campaign.json"
#: Folder of the chunk files inside the campaign directory.
RESULTS = "results"
#: Folder where damaged files are moved (never deleted).
QUARANTINE = "quarantine"
#: The lock file of a campaign directory, present while a campaign writes it
#: (:class:`testbed.campaign.store.CampaignLock`).
LOCK = "campaign.lock"
_KEYS = frozenset({"schema_version", "scenario", "controllers", "runs", "seed", "chunk_size"})


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs.

    Parameters
    ----------
    scenario : Scenario
        The experiment (resolved, stored whole in the manifest).
    controllers : tuple of str
        Controller names or ``.npz`` paths, as :func:`controllers.registry.make_controller`
        takes them (on a cluster every worker must be able to resolve them).
    runs : int
        Runs per controller.
    seed : int
        Campaign seed; run i's realization seed is derived from child i of its SeedSequence.
    chunk_size : int, optional
        Runs per chunk (unit of work, of batching and of storage); default
        :func:`default_chunk_size` of the scenario.

    Raises
    ------
    CampaignError
        On repeated or missing controllers, or a count that is not an integer in range.

    """

    scenario: Scenario
    controllers: tuple[str, ...]
    runs: int
    seed: int = 0
    chunk_size: int = None  # type: ignore[assignment]  # None: resolved in __post_init__

    def __post_init__(self) -> None:
        if self.chunk_size is None:
            object.__setattr__(self, "chunk_size", default_chunk_size(self.scenario))
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise CampaignError(f"controllers must be distinct and non-empty, got "
                                f"{list(self.controllers)}")
        for name, value, lo in (("runs", self.runs, 1), ("seed", self.seed, 0),
                                ("chunk_size", self.chunk_size, 1)):
            if not isinstance(value, (int, np.integer)) or value < lo:
                raise CampaignError(f"{name} must be an integer >= {lo}, got {value!r}")
        if self.runs > MAX_RUNS:
            raise CampaignError(f"runs must be at most {MAX_RUNS:,} per campaign, got "
                                f"{self.runs:,}; split the study into campaigns of other seeds")
        steps = max(1, round(self.scenario.duration_s / CONTROL_PERIOD_S))
        if min(self.chunk_size, self.runs) * steps > MAX_CHUNK_STEPS:
            raise CampaignError(
                f"a chunk of {min(self.chunk_size, self.runs)} runs x {steps} steps does not fit "
                f"the limit of {MAX_CHUNK_STEPS:,} steps per chunk (its logs are held in "
                f"memory); use a chunk size of at most {max(1, MAX_CHUNK_STEPS // steps)}")
        try:  # the manifest is plain JSON: no NaN or Infinity in it
            json.dumps(self.scenario.to_dict(), allow_nan=False)
        except ValueError:
            raise CampaignError(f"scenario {self.scenario.name!r} holds a number that is not "
                                "finite (NaN or inf); a campaign stores finite scenarios "
                                "only") from None

    def seeds(self) -> list[int]:
        """Realization seed of every run.

        Returns
        -------
        list of int
            ``runs`` 63-bit seeds, one per child of ``SeedSequence(seed).spawn(runs)``.

        """
        children = np.random.SeedSequence(self.seed).spawn(self.runs)
        return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]

    def chunks(self, pins: dict[str, Any] | None = None) -> list[Chunk]:
        """Every chunk of the campaign, controller by controller, in run order.

        Parameters
        ----------
        pins : dict, optional
            The controller pins (:func:`testbed.campaign.pins.make_pins` ``["controllers"]``):
            each chunk then builds its controller from the pinned source and checks the pin.

        """
        from testbed.campaign.pins import source

        seeds, out = self.seeds(), []
        for ci, name in enumerate(self.controllers):
            pin = None if pins is None else pins[name]
            for j, lo in enumerate(range(0, self.runs, self.chunk_size)):
                runs = tuple(range(lo, min(lo + self.chunk_size, self.runs)))
                out.append(Chunk(self.scenario, name, ci, j, runs,
                                 tuple(seeds[r] for r in runs), source(name, pin), pin))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the manifest)."""
        return {"schema_version": SCHEMA_VERSION, "scenario": self.scenario.to_dict(),
                "controllers": list(self.controllers), "runs": self.runs, "seed": self.seed,
                "chunk_size": self.chunk_size}

    @classmethod
    def from_dict(cls, data: Any, where: str = "manifest") -> CampaignSpec:
        """Rebuild from :meth:`to_dict` output, refusing anything else.

        Parameters
        ----------
        data : Any
            Parsed JSON.
        where : str
            Where ``data`` came from (a path), for the error message.

        Raises
        ------
        ResultsFileError
            On other keys or another schema version.

        """
        if not isinstance(data, dict) or set(data) != _KEYS:
            found = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ResultsFileError(f"{where}: expected keys {sorted(_KEYS)}, got {found}")
        if data["schema_version"] != SCHEMA_VERSION:
            raise ResultsFileError(f"{where}: schema_version {data['schema_version']!r}, "
                                   f"expected {SCHEMA_VERSION}")
        return cls(Scenario.from_dict(data["scenario"]), tuple(data["controllers"]),
                   data["runs"], data["seed"], data["chunk_size"])


@dataclass(frozen=True)
class Chunk:
    """Runs ``runs`` (with realization ``seeds``) of controller ``controller``: one task.

    Parameters
    ----------
    scenario : Scenario
        The campaign's experiment.
    controller : str
        Controller name or ``.npz`` path.
    controller_index : int
        Position of ``controller`` in the campaign's controllers.
    index : int
        Position of the chunk among the controller's chunks.
    runs : tuple of int
        Run indices, in order (consecutive, or the failed ones of a chunk re-run).
    seeds : tuple of int
        Realization seed of each run.
    source : str, optional
        What to build (the pinned absolute path of a controller file); default ``controller``.
    pin : dict, optional
        The controller's pin; the worker refuses to run when the controller differs from it.

    """

    scenario: Scenario
    controller: str
    controller_index: int
    index: int
    runs: tuple[int, ...]
    seeds: tuple[int, ...] = field(repr=False)
    source: str | None = None
    pin: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    def only(self, runs: set[int]) -> Chunk:
        """The same chunk restricted to ``runs`` (to re-run its failed runs)."""
        keep = [i for i, r in enumerate(self.runs) if r in runs]
        return dataclasses.replace(self, runs=tuple(self.runs[i] for i in keep),
                                   seeds=tuple(self.seeds[i] for i in keep))

    @property
    def name(self) -> str:
        """File stem of the chunk's results, ``c<controller>-<chunk>``."""
        return f"c{self.controller_index:02d}-{self.index:05d}"


def default_chunk_size(scenario: Scenario) -> int:
    """Runs per chunk for ``scenario``: about :data:`DEFAULT_CHUNK_STEPS` system-steps.

    Between 1 and :data:`DEFAULT_CHUNK_SIZE` (the ``paper`` scenario's 7 s runs: 14).
    """
    steps = max(1, round(scenario.duration_s / CONTROL_PERIOD_S))
    return max(1, min(DEFAULT_CHUNK_SIZE, DEFAULT_CHUNK_STEPS // steps))


#: Chunks per controller of a campaign sized for throughput (:func:`throughput_chunk_size`).
THROUGHPUT_CHUNKS = 4


def throughput_chunk_size(runs: int) -> int:
    """Runs per chunk for throughput: each controller's runs in :data:`THROUGHPUT_CHUNKS` chunks.

    At most :data:`DEFAULT_CHUNK_SIZE`; it depends on the run count only, so a campaign's pins
    do not depend on the machine. A chunk is one lockstep batch, whose per-step Python work is
    shared by its runs: 400 ``dsa_mu`` runs took 45.3 s in 14-run chunks and 29.7 s in 200-run
    ones (2 workers), so a study that wants its result rather than fine-grained progress and
    interrupts asks for this size.
    """
    return max(1, min(DEFAULT_CHUNK_SIZE, -(-int(runs) // THROUGHPUT_CHUNKS)))
