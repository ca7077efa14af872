"""The package installs anywhere: the wheel carries the arm's MJCF and the stored controllers.

The wheel is built from a copy of the source tree (offline: no build isolation), its contents
are checked, and it is installed (non-editable) into a fresh target directory from which a
``python -m testbed run`` in another working directory finds its arm and its controllers.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_ANYWHERE = shutil.ignore_patterns("__pycache__", "*.egg-info", ".*_cache", "*.mp4")
#: Working folders at the top of a checkout (outputs, environments), not part of the source.
_AT_TOP = {".git", ".venv", "build", "dist", "report", "out", "results", "runs"}


def _skip(folder: str, names: list[str]) -> set[str]:
    top = {n for n in names if n in _AT_TOP} if Path(folder) == ROOT else set()
    return top | set(_ANYWHERE(folder, names))


def _copy_source(src: Path) -> None:
    """The files a clean checkout would have: git's tracked and not-ignored ones, else the tree.

    Copying what git would commit (not the working tree) catches a source file that an ignore
    pattern hides from every clone.
    """
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:  # not a git checkout (an sdist, say): the tree as it is
        shutil.copytree(ROOT, src, ignore=_skip)
        return
    for rel in listed.stdout.splitlines():
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = tmp_path_factory.mktemp("src") / "tree"
    _copy_source(src)
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(out), str(src)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    wheels = list(out.glob("*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def _source_files(folder: Path, pattern: str) -> set[str]:
    return {p.name for p in folder.glob(pattern)}


def test_wheel_holds_every_package_the_assets_and_the_stored_controllers(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = {p.relative_to(ROOT).as_posix() for pkg in ("testbed", "controllers")
                for p in (ROOT / pkg).rglob("__init__.py")}
    assert packages <= names, sorted(packages - names)
    for xml in _source_files(ROOT / "assets" / "arm3", "*.xml"):
        assert f"testbed/arm/assets/arm3/{xml}" in names
    stored = _source_files(ROOT / "controllers" / "synthesized", "*.npz") | _source_files(
        ROOT / "controllers" / "synthesized", "*.json")
    assert {"dsa_mu.npz", "dsa_mu.json", "outer_loop.model.npz"} <= stored
    for name in stored:
        assert f"controllers/synthesized/{name}" in names
    assert not any(n.startswith(("tests/", "scripts/", "docs/")) for n in names)


def test_installed_wheel_runs_from_another_directory(wheel: Path, tmp_path: Path) -> None:
    target, elsewhere = tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target",
         str(target), str(wheel)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    env = dict(os.environ, PYTHONPATH=str(target))
    where = subprocess.run(
        [sys.executable, "-c", "import testbed, controllers.registry as r, testbed.arm.model as m;"
         "print(testbed.__file__); print(r.SYNTHESIZED_DIR); print(m.SCENE_XML)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120)
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert line.startswith(str(target)), where.stdout  # the installed copy, not the source
    run = subprocess.run(
        [sys.executable, "-m", "testbed", "run", "--scenario", "paper", "--set", "duration=2.5",
         "--controller", "dsa_mu", "--out", str(elsewhere / "out")],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "scenario paper+custom, seed 0" in run.stdout
    assert (elsewhere / "out" / "metrics.json").is_file()


#: Distributions whose import name is not their name with "-" for "_".
_DISTRIBUTION = {"PIL": "pillow", "distributed": "dask"}


def _imported_distributions() -> set[str]:
    """Third-party distributions the package code imports (module level or in functions)."""
    found: set[str] = set()
    for pkg in ("testbed", "controllers"):
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split(".")[0])
    third = found - set(sys.stdlib_module_names) - {"testbed", "controllers"}
    return {_DISTRIBUTION.get(m, m.lower().replace("_", "-")) for m in third}


def test_dependencies_are_what_the_code_imports_each_with_bounds() -> None:
    """Every import is declared, every declaration imported, each with a lower and upper bound.

    cvxpy brings its own solvers (Clarabel for the full-scaling mu bound), so they are not
    declared; dm_env is imported beside dm_control, so it is.
    """
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {}
    for spec in project["dependencies"]:
        name = re.split(r"[\[<>=!~; ]", spec, maxsplit=1)[0].lower().replace("_", "-")
        declared[name] = spec
    imported = _imported_distributions()
    assert imported - declared.keys() == set(), "imported but not declared"
    assert declared.keys() - imported == set(), "declared but imported nowhere"
    unbounded = [s for s in declared.values() if ">=" not in s or "<" not in s]
    assert not unbounded, f"dependencies need a lower and an upper bound: {unbounded}"
