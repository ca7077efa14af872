"""The robust-control toolkit stands alone: importing and using it loads nothing of the testbed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]

# Runs in a fresh interpreter, so modules imported by pytest or other tests do not count.
_PROBE = """
import json, sys
import numpy as np
import controllers.robust
from controllers.robust import mussv
res = mussv(np.array([[1.0, 2.0], [0.5j, -1.0]]), [[1, 0], [1, 0]])
assert 0.0 < res.lower <= res.upper * (1 + 1e-9), (res.lower, res.upper)
bad = sorted(m for m in sys.modules
             if m == "testbed" or m.startswith("testbed.") or m.split(".")[0] == "mujoco")
print(json.dumps({"bad": bad, "upper": res.upper}))
"""


def _probe() -> dict[str, object]:
    out = subprocess.run([sys.executable, "-c", _PROBE], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_toolkit_imports_nothing_of_the_testbed_or_mujoco() -> None:
    result = _probe()
    assert result["bad"] == [], f"controllers.robust pulled in {result['bad']}"
    assert result["upper"] > 0
