"""Table III and Fig. 8 as files: the designs' robustness written as Markdown, JSON and a plot."""

from testbed.study.robustness.store import analyze

__all__ = ["analyze"]
