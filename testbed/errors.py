"""The testbed's exception hierarchy.

Every error the testbed raises on purpose derives from :class:`TestbedError`, and also from
the builtin it refines, so ``except ValueError`` keeps working for callers who do not know us.
Messages say what was expected, what arrived and, where there is a list, the valid names.

The robust-control toolkit stands alone and has its own small hierarchy
(:mod:`controllers.robust.errors`: ``RobustError``, ``RobustControlError``,
``SynthesisError``); the command line reports both kinds as one line.
"""

from __future__ import annotations


class TestbedError(Exception):
    """Base class of every error raised on purpose by the testbed."""

    __test__ = False  # keep pytest from collecting this class


class ScenarioError(TestbedError, ValueError):
    """A scenario name, field or file is malformed or unknown."""


class ControllerError(TestbedError, ValueError):
    """A controller name, file, shape or realization is unusable."""


class ModelError(TestbedError, ValueError):
    """The MJCF model is missing a named component or violates an assumption."""


class FilterSolveError(TestbedError, RuntimeError):
    """The filter QP was not solved by the backend (wraps the backend status)."""


class CampaignError(TestbedError, ValueError):
    """A campaign's arguments, directory or manifest do not fit together."""


class ResultsFileError(TestbedError, RuntimeError):
    """A results or manifest file is unreadable, truncated or inconsistent."""


class FigureError(TestbedError, ValueError):
    """Missing or malformed figure input (runs, rows, analysis output)."""


class ReportError(TestbedError, ValueError):
    """A report cannot be written or exported (missing inputs)."""


class ReproduceError(TestbedError, ValueError):
    """A reproduce option or input is invalid."""


class RenderError(TestbedError, ValueError):
    """Bad rendering arguments: frame rate, frame size, camera, frames or output path."""
