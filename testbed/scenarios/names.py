"""Plain file names made from the names a user gives: never a path, never outside the folder.

Controller names can be file paths (``../mine/K.npz``), scenario names come from the user's
JSON (``../../x``, ``paper/quiet``), so every file or folder named after one goes through
:func:`plain_name`: the one rule, used by ``run``, the videos, the falsification folders and
the study's campaign folders.
"""

from __future__ import annotations

import re

#: Characters kept as they are; every run of other characters becomes one ``_``.
_KEEP = r"A-Za-z0-9_.@+=-"


def plain_name(name: str, fallback: str = "unnamed") -> str:
    """``name`` as one plain file name: ``../mine/K.npz`` -> ``mine_K.npz``.

    Separators and every other character outside letters, digits and ``_.@+=-`` become ``_``;
    dots and underscores at the ends go, and runs of dots shrink to one, so the result is
    never ``.``, ``..``, hidden, absolute or a path; ``fallback`` if nothing is left.
    """
    flat = re.sub(rf"[^{_KEEP}]+", "_", str(name)).strip("._")
    return re.sub(r"\.{2,}", ".", flat) or fallback
