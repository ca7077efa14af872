"""Stored LTI controllers: the spec and its files, the executor, MATLAB and python-control imports.

Hands on what ``docs/your-controller.md`` spells: :func:`from_statespace` and :func:`save_lti`.
"""

from controllers.lti.python_control import from_statespace, save_lti

__all__ = ["from_statespace", "save_lti"]
