"""Monte Carlo campaigns: spec, resumable Parquet store, local and Dask executors, CLI.

Names load on first use (PEP 562), so importing :mod:`testbed.campaign.cli` for the command
line pulls in neither pyarrow nor the runner.
"""

from importlib import import_module
from typing import Any

_WHERE = {
    "spec": ("SCHEMA_VERSION", "DEFAULT_CHUNK_SIZE", "MANIFEST", "RESULTS", "QUARANTINE",
             "CampaignSpec", "Chunk"),
    "store": ("atomic_write", "iter_parts", "load_manifest", "quarantine", "read_part",
              "read_results", "rows_to_table", "write_chunk", "write_manifest"),
    "resume": ("prepare",),
    "worker": ("failure_row", "run_chunk", "run_one"),
    "executors": ("DaskExecutor", "LocalExecutor", "available_cpus"),
    "run": ("CampaignReport", "run_campaign"),
}
_MODULE = {name: module for module, names in _WHERE.items() for name in names}
__all__ = sorted(_MODULE)


def __getattr__(name: str) -> Any:
    if name not in _MODULE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_MODULE[name]}"), name)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
