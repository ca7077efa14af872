"""One writer per campaign directory: the lock, its takeover after a crash, and readers beside it.

Real processes run the command line from a small driver that registers ``sleepy_pd`` (a PD
controller that sleeps 5 ms a step), so a campaign is still writing when the second command
comes. Checked: two campaigns started at once (one refused in one line naming the holder, the
other's rows intact), ``--resume`` while the original runs (refused), a lock left by a SIGKILLed
campaign (taken over, with a warning naming the dead holder), ``summarize`` while a campaign
writes (a snapshot, never a checksum error, never a ``--resume`` advice) and on a read-only
campaign (prints; ``--out`` writes elsewhere).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import campaign_rows
from testbed.campaign import read_results
from testbed.campaign.store import LOCK, CampaignLock, lock_holder
from testbed.campaign.summary import format_summary, summarize
from testbed.cli import main
from testbed.errors import CampaignError

ROOT = Path(__file__).resolve().parents[2]
DRIVER = """
import sys, time
from controllers import registry
from controllers.baselines import VelocityPD


class SleepyPD(VelocityPD):
    name = "sleepy_pd"

    def step(self, obs):
        time.sleep(0.005)
        return super().step(obs)


registry.BUILTIN["sleepy_pd"] = SleepyPD
if __name__ == "__main__":
    from testbed.cli import main

    sys.exit(main(sys.argv[1:]))
"""


@pytest.fixture
def started() -> list[subprocess.Popen]:
    """Processes a test started; their sessions are killed afterwards, whatever happened."""
    procs: list[subprocess.Popen] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _campaign(tmp_path: Path, started: list, out: Path, *args: str) -> subprocess.Popen:
    driver = tmp_path / "driver.py"
    if not driver.is_file():
        driver.write_text(DRIVER)
    proc = subprocess.Popen([sys.executable, str(driver), *args, "--out", str(out),
                             "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    started.append(proc)
    return proc


def _sleepy(runs: int = 6) -> tuple[str, ...]:
    """A campaign of ``runs`` sleepy runs of 0.3 s, chunks of 1 (about 1.5 s a chunk)."""
    return ("montecarlo", "--runs", str(runs), "--controllers", "sleepy_pd", "--scenario",
            "paper", "--set", "duration=0.3", "--chunk-size", "1", "--workers", "1")


def _wait_for(predicate, proc: subprocess.Popen, timeout: float = 90) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def _chunks(out: Path) -> int:
    return len(list((out / "results").glob("c*.parquet")))


def test_two_campaigns_started_at_once_one_is_refused_the_other_intact(tmp_path: Path,
                                                                      started) -> None:
    out = tmp_path / "mc"
    common = ("--scenario", "paper", "--set", "duration=0.3", "--chunk-size", "1",
              "--workers", "1", "--runs", "4")
    a = _campaign(tmp_path, started, out, "montecarlo", "--controllers", "pd", *common)
    b = _campaign(tmp_path, started, out, "montecarlo", "--controllers", "sleepy_pd", *common)
    results = [(p.wait(timeout=240), *p.communicate()) for p in (a, b)]
    codes = sorted(r[0] for r in results)
    assert codes == [0, 2], results
    won = next(p for p, r in zip((a, b), results, strict=True) if r[0] == 0)
    refused = next(r for r in results if r[0] == 2)[2].strip()
    assert refused.count("\n") == 0 and refused.startswith("error: ")
    assert "in use" in refused or "already holds a campaign" in refused
    winner = "pd" if won is a else "sleepy_pd"
    rows = campaign_rows(out)
    assert [(r["controller"], r["run"]) for r in rows] == [(winner, i) for i in range(4)]
    assert all(r["failure"] is None for r in rows)
    assert not (out / LOCK).exists()  # released on a clean exit


def test_resume_while_the_campaign_runs_is_refused_naming_it(tmp_path: Path, started,
                                                             capsys) -> None:
    out = tmp_path / "mc"
    first = _campaign(tmp_path, started, out, *_sleepy(4))
    _wait_for(lambda: _chunks(out) >= 1, first)
    holder = lock_holder(out)
    assert holder is not None and holder["pid"] == first.pid
    assert holder["host"] == socket.gethostname() and holder["started"].endswith("Z")
    start = time.monotonic()
    status = main(["montecarlo", "--resume", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    print(f"refused after {time.monotonic() - start:.2f} s: {err}")
    assert status == 2 and err.count("\n") == 0
    assert f"pid {first.pid} on {socket.gethostname()}, started " in err and "in use" in err
    fresh = main(["montecarlo", "--runs", "2", "--controllers", "pd", "--scenario", "paper",
                  "--out", str(out), "--no-progress"])
    assert fresh == 2 and "in use" in capsys.readouterr().err
    assert first.wait(timeout=240) == 0, first.communicate()
    rows = campaign_rows(out)
    assert [r["run"] for r in rows] == list(range(4)) and all(r["failure"] is None for r in rows)


def test_a_lock_left_by_a_killed_campaign_is_taken_over(tmp_path: Path, started,
                                                        capsys) -> None:
    out = tmp_path / "mc"
    first = _campaign(tmp_path, started, out, *_sleepy(5))
    _wait_for(lambda: _chunks(out) >= 1, first)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    assert (out / LOCK).is_file() and json.loads((out / LOCK).read_text())["pid"] == first.pid
    assert lock_holder(out) is None  # nobody holds it: the kernel dropped the dead one's lock
    status = main(["montecarlo", "--resume", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert status == 0, err
    assert f"took over the lock of {out} left by pid {first.pid}" in err
    assert "no longer running" in err
    assert [r["run"] for r in campaign_rows(out)] == list(range(5))
    assert not (out / LOCK).exists()


def test_the_lock_in_process_and_a_stale_file_without_content(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    with CampaignLock(out, warn=pytest.fail):
        assert lock_holder(out)["pid"] == os.getpid()
        with pytest.raises(CampaignError, match=f"in use: a campaign is writing it \\(pid "
                                                f"{os.getpid()}"):
            CampaignLock(out).__enter__()  # a second open file description: refused
    assert lock_holder(out) is None and not (out / LOCK).exists()
    (out / LOCK).write_text("")  # a crash before the holder wrote itself: taken, no warning
    with CampaignLock(out, warn=pytest.fail):
        pass


def test_summarize_while_a_campaign_writes_is_a_snapshot(tmp_path: Path, started,
                                                         capsys) -> None:
    out = tmp_path / "mc"
    proc = _campaign(tmp_path, started, out, "montecarlo", "--runs", "60", "--controllers",
                     "pd,ctc", "--scenario", "paper", "--set", "duration=0.02",
                     "--chunk-size", "1", "--workers", "1")
    _wait_for(lambda: _chunks(out) >= 1, proc)
    taken, seen = 0, []
    while proc.poll() is None:
        try:
            summary = summarize(out)
        except FileNotFoundError:  # the campaign ended between the probe and the read
            break
        if "running" in summary:
            stored = sum(s["rows"] for s in summary["controllers"].values())
            seen.append(stored)
            text = format_summary(summary)
            assert "a snapshot: a campaign is running" in text and "do not --resume" in text
            assert "continue with --resume" not in text
            taken += 1
    assert proc.wait(timeout=240) == 0, proc.communicate()
    print(f"{taken} snapshots, rows seen {seen[:3]} ... {seen[-3:]}")
    assert taken >= 3 and seen == sorted(seen)
    assert main(["summarize", str(out)]) == 0
    assert "running" not in json.loads((out / "summary.json").read_text())
    assert len(read_results(out)) == 120


def test_summarize_cli_during_a_run_writes_nothing_into_the_campaign(tmp_path: Path, started,
                                                                     capsys) -> None:
    out = tmp_path / "mc"
    proc = _campaign(tmp_path, started, out, *_sleepy(4))
    _wait_for(lambda: _chunks(out) >= 1, proc)
    assert main(["summarize", str(out)]) == 0
    captured = capsys.readouterr()
    assert "a snapshot: a campaign is running (pid" in captured.out
    assert "summary.json not written there" in captured.err
    assert not (out / "summary.json").exists()
    assert main(["summarize", str(out), "--json", "--out", str(tmp_path / "elsewhere")]) == 0
    snapshot = json.loads((tmp_path / "elsewhere" / "summary.json").read_text())
    assert snapshot["running"]["pid"] == proc.pid
    proc.kill()


def test_summarize_a_read_only_campaign(tmp_path: Path, monkeypatch, capsys) -> None:
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "2", "--controllers", "pd", "--scenario", "paper",
                 "--set", "duration=0.05", "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    import testbed.campaign.store as store

    def read_only(path, write, before_rename=None):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(store, "atomic_write", read_only)
    if os.geteuid() != 0:  # a real read-only directory where permissions bind the user
        for path in (out, out / "results"):
            path.chmod(0o555)
    assert main(["summarize", str(out)]) == 0
    captured = capsys.readouterr()
    assert "scenario paper+custom, 2 runs per controller" in captured.out
    assert "summary.json not written into" in captured.err and "--out PATH" in captured.err
    monkeypatch.undo()
    target = tmp_path / "copy" / "s.json"
    assert main(["summarize", str(out), "--out", str(target)]) == 0
    assert json.loads(target.read_text())["controllers"]["pd"]["rows"] == 2
    assert not (out / "summary.json").exists()
    for path in (out, out / "results"):
        path.chmod(0o755)
