"""The closed loop: one run (:func:`simulate`) or N runs in lockstep (:func:`run_batch`).

Both engines share the context builder, the step function, the divergence rule, the log and
the metrics; see ``docs/architecture.md``.
"""

from testbed.runner.batched import batch_metrics, run_batch
from testbed.runner.log import RunLog, RunResult
from testbed.runner.single import simulate

__all__ = ["RunLog", "RunResult", "batch_metrics", "run_batch", "simulate"]
