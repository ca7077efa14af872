"""Campaign engine: stored rows, resume after a crash, bad files, Dask and worker loss."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import CPU_KEYS, campaign_rows, shortened
from testbed.campaign import CampaignSpec, DaskExecutor, read_results, run_campaign, run_chunk
from testbed.cli import main as cli_main
from testbed.errors import CampaignError, ResultsFileError
from testbed.runner import simulate

ROOT = Path(__file__).resolve().parents[2]


def _spec(runs: int = 12, controllers: tuple[str, ...] = ("pd", "ctc"), chunk: int = 4,
          duration: float = 0.3) -> CampaignSpec:
    return CampaignSpec(shortened("paper", duration), controllers, runs, seed=11,
                        chunk_size=chunk)




@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted local run of the default spec."""
    out = tmp_path_factory.mktemp("reference")
    run_campaign(out, _spec(), progress=False)
    return out


def test_seeds_chunks_and_rows(reference: Path) -> None:
    spec = _spec()
    seeds = spec.seeds()
    assert seeds == _spec().seeds() and len(set(seeds)) == spec.runs
    assert CampaignSpec(spec.scenario, spec.controllers, 20, 11).seeds()[:12] == seeds
    assert CampaignSpec(spec.scenario, spec.controllers, 12, 12).seeds() != seeds
    runs = [(c.controller, r) for c in spec.chunks() for r in c.runs]
    assert sorted(runs) == sorted((n, r) for n in spec.controllers for r in range(12))
    rows = campaign_rows(reference)
    assert [(r["controller"], r["run"]) for r in rows] == [
        (n, i) for n in spec.controllers for i in range(12)]
    assert [r["seed"] for r in rows[:12]] == seeds
    # A stored row is the single runner's metrics for that seed (pd: bit for bit).
    from controllers.baselines import VelocityPD

    single = simulate(spec.scenario, VelocityPD(), seeds[5]).metrics
    assert {k: v for k, v in single.items() if k not in CPU_KEYS | {"code_version"}} == {
        k: v for k, v in rows[5].items() if k not in ("run", "chunk")}


def test_failed_runs_become_rows() -> None:
    spec = CampaignSpec(shortened("nominal", 0.1), ("missing_file.npz",), 3, chunk_size=3)
    rows = run_chunk(spec.chunks()[0])
    assert [r["run"] for r in rows] == [0, 1, 2]
    assert all("ControllerError" in r["failure"] and r["rmse_m"] is None for r in rows)


def test_existing_directory_and_mismatched_resume_are_refused(reference: Path,
                                                               tmp_path: Path) -> None:
    with pytest.raises(CampaignError, match="already holds a campaign; pass --resume"):
        run_campaign(reference, _spec(), progress=False)
    with pytest.raises(CampaignError, match="other settings"):
        run_campaign(reference, _spec(runs=13), resume=True, progress=False)
    with pytest.raises(CampaignError, match="nothing to resume"):
        run_campaign(tmp_path / "empty", _spec(), resume=True, progress=False)
    report = run_campaign(reference, resume=True, progress=False)  # complete: nothing to do
    assert report.rows_written == 0 and report.rows_total == 24


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "testbed", *args]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["crash", "ctrl-c"])
def test_interrupt_then_resume_gives_every_row_once(sig, tmp_path: Path) -> None:
    out = tmp_path / "mc"
    args = ["montecarlo", "--runs", "40", "--controllers", "pd", "--scenario", "paper",
            "--duration", "0.8", "--seed", "5", "--chunk-size", "2", "--out", str(out),
            "--no-progress"]
    proc = subprocess.Popen(_cli(*args), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(list((out / "results").glob("*.parquet"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.002)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    stored = len(list((out / "results").glob("*.parquet")))
    print(f"interrupted after {stored} of 20 chunks")
    assert 3 <= stored < 20, "the campaign must be interrupted in the middle"
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "--resume" in stderr
    (out / "results" / ".c00-00099.parquet.tmp-1").write_bytes(b"half a file")  # crash debris
    assert cli_main(["montecarlo", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert not list((out / "results").glob("*tmp*"))
    ref = tmp_path / "ref"
    assert cli_main([a if a != str(out) else str(ref) for a in args]) == 0
    rows = campaign_rows(out)
    assert len(rows) == 40 and len({r["run"] for r in rows}) == 40
    assert rows == campaign_rows(ref)


def test_truncated_results_file_is_an_error_with_a_recovery_path(reference: Path,
                                                                  tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    run_campaign(out, _spec(), progress=False)
    victim = out / "results" / "c01-00001.parquet"
    original = victim.read_bytes()
    victim.write_bytes(original[: len(original) // 2])
    with pytest.raises(ResultsFileError, match=r"c01-00001.parquet fails its checksum.*--resume"):
        read_results(out)
    assert cli_main(["summarize", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--resume" in err
    report = run_campaign(out, resume=True, progress=False, warn=lambda m: None)
    assert report.rows_written == 4  # exactly the damaged chunk's runs
    assert (out / "quarantine" / "c01-00001.parquet").read_bytes() == original[
        : len(original) // 2]  # kept, never deleted
    assert campaign_rows(out) == campaign_rows(reference)


def test_damaged_manifest_and_foreign_files(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "mc"
    run_campaign(out, _spec(), progress=False)
    (out / "campaign.json").write_text('{"schema_version": 1, "runs": ')
    with pytest.raises(ResultsFileError, match="campaign.json is damaged.*--resume"):
        read_results(out)
    assert cli_main(["montecarlo", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert json.loads((out / "campaign.json").read_text())["runs"] == 12
    assert campaign_rows(out) == campaign_rows(reference)
    # A chunk file copied under another chunk's name is caught, not double counted.
    parts = out / "results"
    (parts / "c00-00002.parquet").write_bytes((parts / "c00-00000.parquet").read_bytes())
    with pytest.raises(ResultsFileError, match="c00-00002.parquet fails its checksum"):
        read_results(out)
    # Without the manifest, the copy fails the check of the runs its name stands for.
    (out / "campaign.json").unlink()
    with pytest.raises(ResultsFileError, match="c00-00002.parquet has no checksum"):
        read_results(out)


def test_cli_errors_are_one_line(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "mc")
    cases = [
        (["montecarlo", "--runs", "3", "--controllers", "nope", "--scenario", "paper",
          "--out", out], "unknown controller 'nope'"),
        (["montecarlo", "--runs", "3", "--controllers", "pd", "--out", out], "--scenario"),
        (["summarize", out], "holds no campaign"),
    ]
    for argv, message in cases:
        assert cli_main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and err.count("\n") == 0


@pytest.fixture(scope="module")
def dask_cluster():
    with DaskExecutor(local_workers=2) as executor:
        yield executor


def test_dask_local_cluster_gives_the_local_rows(dask_cluster, reference: Path,
                                                 tmp_path: Path) -> None:
    assert len(dask_cluster.worker_pids()) == 2
    run_campaign(tmp_path, _spec(), executor=dask_cluster, progress=False)
    assert campaign_rows(tmp_path) == campaign_rows(reference)


def test_worker_loss_still_gives_every_row_once(dask_cluster, tmp_path: Path) -> None:
    spec = _spec(runs=24, controllers=("pd",), chunk=2, duration=1.0)
    pids = dask_cluster.worker_pids()
    killed: list[int] = []

    def kill_one(chunk, path) -> None:
        if killed:
            return
        busy = [a for a, keys in dask_cluster.client.processing().items() if keys and a in pids]
        assert busy, "the killed worker must hold work"
        pid = pids[busy[0]]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    run_campaign(tmp_path / "lost", spec, executor=dask_cluster, progress=False,
                 on_chunk=kill_one)
    assert killed
    rows = campaign_rows(tmp_path / "lost")
    assert sorted(r["run"] for r in rows) == list(range(24))
    run_campaign(tmp_path / "ref", spec, progress=False)
    assert rows == campaign_rows(tmp_path / "ref")
