"""Interrupts of a real pool campaign: SIGINT/SIGTERM exit fast and clean; SIGKILL leaves no worker.

Each test runs the command line (``testbed.cli.main``) from a small driver script that also
registers ``slow_pd``, a PD controller that sleeps 20 ms per step (the spawned workers import the
driver too, so they know it). The campaign interleaves fast ``pd`` chunks with ``slow_pd`` chunks
of about 20 s: once two ``pd`` chunks are stored, both workers are inside a slow chunk, so an
interrupt that waited for the runs in flight, or a worker that outlived its parent, would show.
The process tree comes from /proc.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from testbed.campaign import read_results

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
DRIVER = """
import sys, time
from controllers import registry
from controllers.baselines import VelocityPD


class SlowPD(VelocityPD):
    name = "slow_pd"

    def step(self, obs):
        time.sleep(0.02)
        return super().step(obs)


registry.BUILTIN["slow_pd"] = SlowPD
if __name__ == "__main__":
    from testbed.cli import main

    sys.exit(main(sys.argv[1:]))
"""


def _ppids() -> dict[int, int]:
    """Parent pid of every live (non-zombie) process, from /proc."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        state, ppid = stat.rpartition(")")[2].split()[:2]
        if state not in ("Z", "X"):
            out[int(entry)] = int(ppid)
    return out


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    ppids, found, frontier = _ppids(), set(), {pid}
    while frontier:
        frontier = {p for p, pp in ppids.items() if pp in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    live = _ppids()
    return {p for p in pids if p in live}


def tracker(pids: set[int]) -> set[int]:
    """The multiprocessing resource tracker among ``pids`` (it exits when its parent has)."""
    found = set()
    for pid in pids:
        try:
            if b"resource_tracker" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.add(pid)
        except OSError:
            pass
    return found


@pytest.fixture
def started() -> list[subprocess.Popen]:
    """Processes a test started; their sessions are killed afterwards, whatever happened."""
    procs: list[subprocess.Popen] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _start(tmp_path: Path, started: list[subprocess.Popen]
           ) -> tuple[subprocess.Popen, set[int], set[int], Path]:
    """The pool campaign (2 workers), once 2 pd chunks are stored and both workers are busy."""
    driver, out = tmp_path / "driver.py", tmp_path / "mc"
    driver.write_text(DRIVER)
    args = [sys.executable, str(driver), "montecarlo", "--runs", "6", "--controllers",
            "pd,slow_pd", "--scenario", "paper", "--set", "duration=0.5", "--chunk-size", "2",
            "--workers", "2", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    started.append(proc)
    deadline = time.monotonic() + 90
    while len(list((out / "results").glob("c*.parquet"))) < 2 and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    children = descendants(proc.pid)
    workers = children - tracker(children)
    assert len(workers) >= 2, f"the pool workers must be running, found {children}"
    return proc, workers, children, out


@pytest.mark.parametrize("sig, group", [(signal.SIGINT, False), (signal.SIGTERM, True)],
                         ids=["sigint-main", "sigterm-group"])
def test_interrupt_exits_fast_with_every_finished_chunk_and_no_worker(sig, group, tmp_path: Path,
                                                                      started) -> None:
    proc, workers, children, out = _start(tmp_path, started)
    start = time.monotonic()
    os.killpg(proc.pid, sig) if group else proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=15)
    took = time.monotonic() - start
    left = alive(workers)  # the pool's workers: gone before the main process exits
    while alive(children) and time.monotonic() - start < 5.0:  # the resource tracker follows
        time.sleep(0.01)
    print(f"{signal.Signals(sig).name} to {'group' if group else 'main'}: exit after {took:.2f} s"
          f", status {proc.returncode}, workers left {left}, all children gone after "
          f"{time.monotonic() - start:.2f} s")
    assert proc.returncode == 130 and took < 5.0
    assert not left and not alive(children), f"left behind: {left or alive(children)}"
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr and "--resume" in lines[0], stderr
    stored = read_results(out).to_pylist()  # every stored chunk verifies
    assert [(r["controller"], r["run"]) for r in stored] == [("pd", i) for i in range(4)]
    assert all(r["failure"] is None for r in stored)


def test_sigkill_of_the_main_process_takes_the_workers_with_it(tmp_path: Path, started) -> None:
    proc, _, workers, out = _start(tmp_path, started)
    proc.kill()
    proc.wait(timeout=10)
    start = time.monotonic()
    while alive(workers) and time.monotonic() - start < 15:
        time.sleep(0.05)
    took = time.monotonic() - start
    print(f"SIGKILL of the main process: workers gone after {took:.2f} s")
    assert not alive(workers) and took < 10.0
    assert len(read_results(out)) == 4  # the two pd chunks, whole


def test_a_worker_whose_parent_dies_exits_by_itself(tmp_path: Path, started) -> None:
    """The polling watchdog alone (no parent-death signal): the orphan exits within 10 s."""
    child = ("import os, threading, time; from testbed.campaign.pool import _watch_parent; "
             "threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start(); "
             "print(os.getpid(), flush=True); time.sleep(60)")
    parent = (f"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', {child!r}]);"
              " time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", parent], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True, start_new_session=True)
    started.append(proc)
    orphan = int(proc.stdout.readline())
    proc.kill()
    proc.wait(timeout=10)
    start = time.monotonic()
    while alive({orphan}) and time.monotonic() - start < 15:
        time.sleep(0.05)
    took = time.monotonic() - start
    print(f"orphaned worker exited after {took:.2f} s")
    assert not alive({orphan}) and took < 10.0


def test_a_killed_pool_worker_costs_its_chunk_once(tmp_path: Path) -> None:
    from conftest import shortened
    from testbed.campaign import CampaignSpec, LocalExecutor, run_campaign

    spec = CampaignSpec(shortened("paper", 0.5), ("pd",), 16, seed=2, chunk_size=2)
    before = descendants(os.getpid())
    killed: list[int] = []

    def kill_a_worker(chunk, path) -> None:
        ours = descendants(os.getpid()) - before
        workers = sorted(ours - tracker(ours))
        if not killed and workers:
            os.kill(workers[0], signal.SIGKILL)
            killed.append(workers[0])

    run_campaign(tmp_path / "mc", spec, executor=LocalExecutor(2), progress=False,
                 on_chunk=kill_a_worker)
    assert killed and not alive(set(killed))
    rows = read_results(tmp_path / "mc").to_pylist()
    assert [r["run"] for r in rows] == list(range(16)) and all(r["failure"] is None for r in rows)
    run_campaign(tmp_path / "ref", spec, executor=LocalExecutor(1), progress=False)
    cpu = {"cpu_ms_mean", "cpu_ms_p95", "cpu_ms_max"}
    assert [{k: v for k, v in r.items() if k not in cpu} for r in rows] == [
        {k: v for k, v in r.items() if k not in cpu}
        for r in read_results(tmp_path / "ref").to_pylist()]
