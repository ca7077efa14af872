"""Result files replaced together: an interrupted rewrite leaves the previous set, never a mix."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from testbed.campaign import signals as fileset
from testbed.campaign.signals import RUN_ID_FILE, check_together, read_run_id, write_together
from testbed.cli import main
from testbed.errors import TestbedError
from testbed.study.falsify.store import FALSIFY_MD, WORST_TOML, load_results


def _texts(run: str) -> dict:
    return {name: (lambda p, n=name: p.write_text(f"{n} of {run}\n")) for name in ("a.json",
                                                                                  "b.md")}


def _state(out: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(out.iterdir())}


def test_a_set_is_written_and_replaced_whole(tmp_path) -> None:
    out = tmp_path / "r"
    paths = write_together(out, _texts("one"), "111111111111")
    assert sorted(paths) == ["a.json", "b.md", RUN_ID_FILE]
    write_together(out, _texts("two"), "222222222222")
    assert _state(out) == {"a.json": "a.json of two\n", "b.md": "b.md of two\n",
                           RUN_ID_FILE: "222222222222\n"}  # no staging folder left


def test_an_interrupt_while_writing_leaves_the_previous_set(tmp_path) -> None:
    out = tmp_path / "r"
    write_together(out, _texts("one"), "111111111111")
    before = _state(out)

    def interrupted(path: Path) -> None:
        path.write_text("half")
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C half way through the second file

    with pytest.raises(KeyboardInterrupt):
        write_together(out, {"a.json": lambda p: p.write_text("new"), "b.md": interrupted},
                       "222222222222")
    assert _state(out) == before


def test_a_signal_during_the_moves_waits_until_every_file_is_in(tmp_path, monkeypatch) -> None:
    out = tmp_path / "r"
    write_together(out, _texts("one"), "111111111111")
    real, moved = os.replace, []

    def replace(src, dst) -> None:
        if not moved:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives between the first and second move
        real(src, dst)
        moved.append(Path(dst).name)

    def terminate(signum, frame) -> None:
        raise SystemExit(143)

    monkeypatch.setattr(fileset.os, "replace", replace)
    old = signal.signal(signal.SIGTERM, terminate)
    try:
        with pytest.raises(SystemExit):
            write_together(out, _texts("two"), "222222222222")
    finally:
        signal.signal(signal.SIGTERM, old)
    assert moved == ["a.json", "b.md", RUN_ID_FILE]  # the handler ran after the last move
    assert read_run_id(out) == "222222222222" and "two" in (out / "b.md").read_text()


@pytest.mark.parametrize("name", ["../escape.json", "/tmp/abs.json", "sub/x.md", "", "..",
                                  RUN_ID_FILE])
def test_names_that_would_leave_the_folder_are_refused(tmp_path, name) -> None:
    with pytest.raises(TestbedError, match="plain file name"):
        write_together(tmp_path / "r", {name: lambda p: p.write_text("x")}, "1" * 12)
    assert not (tmp_path / "escape.json").exists()


def test_a_mix_of_two_runs_is_refused(tmp_path) -> None:
    out = tmp_path / "r"
    write_together(out, _texts("one"), "111111111111")
    assert check_together(out, {"a.json": "111111111111", "b.md": None}) == "111111111111"
    with pytest.raises(TestbedError, match="b.md is run 222222222222"):
        check_together(out, {"a.json": "111111111111", "b.md": "222222222222"})
    (out / RUN_ID_FILE).unlink()  # a set without its marker is judged by its files
    with pytest.raises(TestbedError, match="mixed"):
        check_together(out, {"a.json": "111111111111", "b.md": "222222222222"})


def _falsify(out: Path, budget: int) -> int:
    return main(["falsify", "--controller", "mu", "--scenario", "paper", "--set",
                 "duration=2.5", "--budget", str(budget), "--no-mu", "--out", str(out)])


def test_falsify_files_are_one_set_and_a_swapped_file_is_caught(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert _falsify(a, 4) == 0 and _falsify(b, 5) == 0
    data = json.loads((a / "falsify.json").read_text())
    assert read_run_id(a) == data["run_id"]
    for name in (WORST_TOML, FALSIFY_MD):
        assert f"Run id: {data['run_id']}" in (a / name).read_text().replace("`", "")
    assert load_results(a)[0]["run_id"] == data["run_id"]
    (a / FALSIFY_MD).write_bytes((b / FALSIFY_MD).read_bytes())  # a file of another search
    with pytest.raises(TestbedError, match="mixed"):
        load_results(a)


def test_sigint_to_a_falsify_rewrite_leaves_the_previous_search(tmp_path) -> None:
    """A 4-simulation search, then a 30-simulation one into the same folder, Ctrl-C'd."""
    out = tmp_path / "f"
    assert _falsify(out, 4) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    script = tmp_path / "go.py"
    script.write_text(textwrap.dedent(f"""
        import os, signal, threading
        from testbed.study.falsify import store
        real = store.write_trace_csv
        def slow(data, path):  # the interrupt arrives while the new set is being staged
            real(data, path)
            os.kill(os.getpid(), signal.SIGINT)
        store.write_trace_csv = slow
        from testbed.cli import main
        if __name__ == "__main__":
            raise SystemExit(main(["falsify", "--controller", "mu", "--scenario", "paper",
                                   "--set", "duration=2.5", "--budget", "6", "--no-mu",
                                   "--out", {str(out)!r}]))
    """))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode != 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert load_results(out)[0]["budget"] == 4
