"""The robust-control toolkit's exceptions.

The toolkit stands alone: it imports nothing of the rest of the project, so it defines its
own small hierarchy. Every error derives from :class:`RobustError` and from the builtin it
refines, so ``except ValueError`` keeps working for callers who do not know us.
"""

from __future__ import annotations


class RobustError(Exception):
    """Base class of every error raised on purpose by the robust-control toolkit."""


class RobustControlError(RobustError, ValueError):
    """Invalid input to the toolkit (shapes, block structure, arguments)."""


class SynthesisError(RobustError, RuntimeError):
    """A synthesis step failed: no feasible gamma, Riccati failure, unstable candidate."""
