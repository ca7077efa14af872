"""The rules of the house (docs/architecture.md), checked on the code's own imports.

- the layers import one way: each package only from the layers below it (the table below);
- no import circle between modules (function-level imports included);
- no module over ~300 lines and no function over ~60 without a reason at its top;
- importing the arm or the controllers loads no rendering and sets no environment variable;
- no folder holds more than 12 rooms, no family hides behind a name prefix, and
  docs/architecture.md names every module.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("testbed", "controllers")
#: What each layer may import from the project (by module-name prefix), bottom up.
ALLOWED: dict[str, tuple[str, ...]] = {
    "controllers.robust": ("controllers.robust",),
    "testbed.errors": (),
    "testbed.arm": ("testbed.arm", "testbed.errors"),
    "controllers": ("controllers", "testbed.arm", "testbed.errors"),
    "testbed.scenarios": ("testbed.scenarios", "testbed.arm", "testbed.errors"),
    "testbed.runner": ("testbed.runner", "testbed.scenarios", "controllers", "testbed.arm",
                       "testbed.errors"),
    "testbed.design": ("testbed.design", "testbed.runner", "testbed.scenarios", "controllers",
                       "testbed.arm", "testbed.errors"),
    "testbed.offscreen": (),
    "testbed.media": ("testbed.media", "testbed.offscreen", "testbed.runner", "testbed.scenarios",
                      "controllers", "testbed.arm", "testbed.errors"),
    "testbed.envs": ("testbed.envs", "testbed.offscreen", "testbed.media", "testbed.runner",
                     "testbed.scenarios", "controllers", "testbed.arm", "testbed.errors"),
    "testbed.campaign": ("testbed.campaign", "testbed.runner", "testbed.scenarios",
                         "controllers", "testbed.arm", "testbed.errors"),
    "testbed.study": ("testbed.study", "testbed.campaign", "testbed.design", "testbed.media",
                      "testbed.runner", "testbed.scenarios", "controllers", "testbed.arm",
                      "testbed.errors"),
    "testbed.cli": ("testbed", "controllers"),
    "testbed.__main__": ("testbed.cli",),
    "testbed": ("testbed.errors",),  # the package face
}
MAX_MODULE_LINES, MAX_FUNCTION_LINES = 300, 60
#: How a module or function says why it is longer than the rule.
REASON = ("Long because", "Long only because")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path, name: str) -> set[str]:
    """Project modules imported anywhere in the file (module level and inside functions)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)  # "from pkg import module"
    return {m for m in found if m in MODULES}


IMPORTS = {name: _imports(path, name) for name, path in MODULES.items()}


def _layer(name: str) -> str:
    return max((k for k in ALLOWED if name == k or name.startswith(k + ".")), key=len)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_each_module_imports_only_the_layers_below_it(name: str) -> None:
    allowed = ALLOWED[_layer(name)]
    bad = sorted(m for m in IMPORTS[name]
                 if not any(m == a or m.startswith(a + ".") for a in allowed))
    assert not bad, f"{name} ({_layer(name)}) may import only {allowed}, imports {bad}"


def test_no_import_circle() -> None:
    """Depth-first search for a cycle; a package face counts as the module it is."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(IMPORTS[node]):
            if nxt == node:
                continue
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for name in sorted(MODULES):
        if name not in state and (cycle := visit(name)):
            pytest.fail("import circle: " + " -> ".join(cycle))


def _has_reason(doc: str | None) -> bool:
    """The reason stands at the top: in the summary line or the paragraph after it."""
    return doc is not None and any(r in "\n\n".join(doc.split("\n\n")[:2]) for r in REASON)


def test_modules_and_functions_are_small_or_say_why() -> None:
    long_modules, long_functions = [], []
    for name, path in MODULES.items():
        text = path.read_text()
        tree = ast.parse(text)
        if len(text.splitlines()) > MAX_MODULE_LINES and not _has_reason(ast.get_docstring(tree)):
            long_modules.append(f"{name} ({len(text.splitlines())} lines)")
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                size = (node.end_lineno or node.lineno) - node.lineno + 1
                if size > MAX_FUNCTION_LINES and not _has_reason(ast.get_docstring(node)):
                    long_functions.append(f"{name}.{node.name} ({size} lines)")
    assert not long_modules, f"modules over {MAX_MODULE_LINES} lines: {long_modules}"
    assert not long_functions, f"functions over {MAX_FUNCTION_LINES} lines: {long_functions}"


def test_one_array_alias_and_one_error_hierarchy() -> None:
    """``Array`` is defined once (testbed.arm.types); errors live in the two errors modules."""
    aliases, errors = [], []
    for name, path in MODULES.items():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Assign | ast.AnnAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                if any(isinstance(t, ast.Name) and t.id == "Array" for t in targets):
                    aliases.append(name)
            if isinstance(node, ast.ClassDef) and node.name.endswith("Error"):
                errors.append(name)
    assert aliases == ["testbed.arm.types"]
    assert set(errors) == {"testbed.errors", "controllers.robust.errors"}


def test_importing_the_arm_and_controllers_sets_no_environment_and_loads_no_renderer() -> None:
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("import os, sys; import controllers.registry, testbed.arm.model; "
            "assert 'MUJOCO_GL' not in os.environ, os.environ.get('MUJOCO_GL'); "
            "bad = [m for m in sys.modules if m.startswith(('testbed.media', 'testbed.runner', "
            "'testbed.scenarios', 'testbed.study', 'testbed.campaign', 'mediapy'))]; "
            "assert not bad, bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


#: Most modules or subpackages a folder may hold at its top level.
MAX_ROOMS = 12


def _folders() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for pkg in PACKAGES:
        for init in sorted((ROOT / pkg).rglob("__init__.py")):
            folder = init.parent
            rooms = [p.name for p in folder.iterdir()
                     if (p.suffix == ".py" and p.name != "__init__.py")
                     or (p.is_dir() and (p / "__init__.py").is_file())]
            out[folder.relative_to(ROOT).as_posix()] = sorted(rooms)
    return out


def test_no_folder_is_crowded() -> None:
    crowded = {f: len(r) for f, r in _folders().items() if len(r) > MAX_ROOMS}
    assert not crowded, f"folders over {MAX_ROOMS} modules or subpackages: {crowded}"


def test_no_family_hides_behind_a_name_prefix() -> None:
    """Three or more modules of one folder named ``PREFIX_*`` / ``PREFIX`` are a folder to make."""
    families = []
    for folder, rooms in _folders().items():
        stems = [r.removesuffix(".py") for r in rooms]
        for prefix in {s.split("_")[0] for s in stems if "_" in s}:
            members = [s for s in stems if s == prefix or s.startswith(prefix + "_")]
            if len(members) >= 3:
                families.append(f"{folder}: {members}")
    assert not families, f"prefix families that could be folders: {families}"


def test_every_module_is_named_in_the_architecture_page() -> None:
    """``docs/architecture.md`` lists each module under its folder's heading."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    sections = {m.group(1): m.group(2) for m in
                re.finditer(r"### `([\w/]+)/`\n(.*?)(?=\n### |\Z)", text, re.S)}
    missing = []
    for path in MODULES.values():
        folder = path.parent.relative_to(ROOT).as_posix()
        if f"`{path.name}`" not in sections.get(folder, ""):
            missing.append(path.relative_to(ROOT).as_posix())
    stale = [f"{folder}/{name}" for folder, body in sections.items()
             for name in re.findall(r"^- `([\w.]+\.py)`", body, re.M)
             if not (ROOT / folder / name).is_file()]
    assert not missing, f"modules docs/architecture.md does not name: {missing}"
    assert not stale, f"docs/architecture.md names modules that do not exist: {stale}"


def test_the_tests_import_the_packages_not_their_mirror_folders() -> None:
    """``tests/controllers/`` mirrors ``controllers/``; the import must find the package."""
    import controllers
    import testbed

    for package in (controllers, testbed):
        assert package.__file__ is not None, f"{package.__name__} is a namespace package"
        assert Path(package.__file__).parent == ROOT / package.__name__
