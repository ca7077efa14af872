"""Monte Carlo campaigns: spec, pinned inputs, verified Parquet store, local and Dask executors.

Names load on first use (PEP 562), so importing :mod:`testbed.cli.campaign` for the command
line pulls in neither pyarrow nor the runner.
"""

from importlib import import_module
from typing import Any

_WHERE = {
    "spec": ("SCHEMA_VERSION", "DEFAULT_CHUNK_SIZE", "DEFAULT_CHUNK_STEPS", "MANIFEST", "RESULTS",
             "QUARANTINE", "CampaignSpec", "Chunk", "default_chunk_size"),
    "pins": ("controller_pin", "make_pins"),
    "parts": ("atomic_write", "iter_parts", "quarantine", "read_part", "rows_to_table"),
    "manifest": ("Manifest", "load_manifest", "manifest_from_parts", "write_manifest"),
    "store": ("CampaignLock", "lock_holder", "open_manifest", "read_results", "write_chunk"),
    "resume": ("Plan", "prepare"),
    "worker": ("failure_row", "run_chunk", "run_one"),
    "pool": ("WorkerPool",),
    "signals": ("CampaignInterrupted",),
    "executors": ("DaskExecutor", "LocalExecutor", "available_cpus"),
    "run": ("CampaignReport", "run_campaign"),
    "summary": ("controller_stats", "format_summary", "summarize"),
}
_MODULE = {name: module for module, names in _WHERE.items() for name in names}
__all__ = sorted(_MODULE)


def __getattr__(name: str) -> Any:
    if name not in _MODULE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_MODULE[name]}"), name)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
