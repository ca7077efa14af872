"""Failures are rows, not statistics: counted apart, out of the RMSE, re-run by --retry-failed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import campaign_rows, shortened
from controllers.baselines import VelocityPD
from controllers.registry import SYNTHESIZED_DIR
from testbed.campaign import (
    CampaignSpec,
    format_summary,
    load_manifest,
    read_results,
    run_campaign,
    run_chunk,
    summarize,
    write_chunk,
)
from testbed.campaign.worker import failure_row
from testbed.cli import main as cli_main
from testbed.errors import CampaignError

SPEC = CampaignSpec(shortened("paper", 0.3), ("pd",), 8, seed=4, chunk_size=4)




@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    run_campaign(out, SPEC, progress=False)
    return out


def _break(out: Path, failed: dict[int, str], diverged: int) -> list[dict]:
    """Rewrite chunk 0 (runs 0-3): runs in ``failed`` raised, run ``diverged`` diverged."""
    manifest = load_manifest(out)
    chunk = manifest.chunks()[0]
    rows = read_results(out).to_pylist()[:4]
    for run, reason in failed.items():
        rows[run] = {**failure_row(SPEC.scenario, "pd", rows[run]["seed"], reason),
                     "run": run, "chunk": 0}
    rows[diverged] = {**rows[diverged], "diverged": True, "failure": "runaway joint speed"}
    write_chunk(out, manifest, chunk, rows)  # stored like any chunk: checksum recorded
    return rows


def test_failed_and_diverged_rows_are_counted_apart_and_rerun(reference: Path, tmp_path: Path,
                                                               capsys) -> None:
    out = tmp_path / "mc"
    shutil.copytree(reference, out)
    good = [r for r in read_results(out).to_pylist() if r["run"] not in (1, 2, 3)]
    _break(out, {1: "FilterSolveError: QP failed", 2: "ControllerError: cannot build"}, 3)
    stats = summarize(out)["controllers"]["pd"]
    assert (stats["rows"], stats["failed"], stats["diverged"], stats["completed"]) == (8, 2, 1, 5)
    rmse = np.array([r["rmse_m"] for r in good])
    assert stats["rmse_mean_m"] == pytest.approx(rmse.mean(), rel=1e-12)
    assert stats["rmse_std_m"] == pytest.approx(rmse.std(ddof=1), rel=1e-12)
    assert stats["min_clearance_m"] == min(r["min_clearance_m"] for r in good)
    assert stats["successes"] == 5 and stats["success_rate"] == 5 / 8  # failed runs count
    assert stats["safety_violation_rate"] == stats["safety_violations"] / 8
    table = format_summary(summarize(out))
    assert "2/8" in table and "1/8" in table and "5/8" in table and "--retry-failed" in table
    capsys.readouterr()
    assert cli_main(["montecarlo", "--out", str(out), "--resume", "--retry-failed",
                     "--no-progress"]) == 0
    assert "2 runs done now (2 failed runs re-run)" in capsys.readouterr().out
    rows = campaign_rows(out)
    assert [r["run"] for r in rows] == list(range(8))
    assert rows[3]["diverged"] and rows[3]["failure"] == "runaway joint speed"  # not re-run
    expect = campaign_rows(reference)
    assert [r for r in rows if r["run"] != 3] == [r for r in expect if r["run"] != 3]
    assert summarize(out)["controllers"]["pd"]["failed"] == 0


def test_retry_failed_needs_resume_and_workers_must_be_positive(tmp_path: Path, capsys) -> None:
    base = ["montecarlo", "--out", str(tmp_path / "mc"), "--runs", "2", "--controllers", "pd",
            "--scenario", "paper"]
    assert cli_main([*base, "--retry-failed"]) == 2
    assert "needs --resume" in capsys.readouterr().err
    for bad in ("0", "-1"):
        with pytest.raises(SystemExit) as exit_info:
            cli_main([*base, f"--workers={bad}"])
        assert exit_info.value.code == 2
        assert "--workers (the local process-pool size) must be a positive integer" in \
            capsys.readouterr().err
    with pytest.raises(CampaignError, match="--workers must be an integer >= 1"):
        from testbed.campaign import LocalExecutor

        LocalExecutor(0)
    assert not (tmp_path / "mc").exists()


def test_run_counts_and_chunks_that_cannot_finish_are_refused_with_the_limit(
        tmp_path: Path, capsys) -> None:
    import time

    from testbed.campaign.spec import MAX_CHUNK_STEPS, MAX_RUNS

    scenario = SPEC.scenario
    start = time.perf_counter()
    with pytest.raises(CampaignError, match="runs must be at most 1,000,000 per campaign"):
        CampaignSpec(scenario, ("pd",), 10**12, chunk_size=4)  # no seeds are drawn first
    assert time.perf_counter() - start < 1.0
    CampaignSpec(scenario, ("pd",), MAX_RUNS, chunk_size=4)  # the limit itself is allowed
    steps = round(scenario.duration_s / 1e-3)
    most = MAX_CHUNK_STEPS // steps
    CampaignSpec(scenario, ("pd",), 2 * most, chunk_size=most)
    with pytest.raises(CampaignError, match=f"use a chunk size of at most {most}"):
        CampaignSpec(scenario, ("pd",), 2 * most, chunk_size=most + 1)
    out = tmp_path / "mc"
    status = cli_main(["montecarlo", "--out", str(out), "--runs", "10000000", "--controllers",
                       "pd", "--scenario", "paper"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "at most 1,000,000" in err[0], err
    assert not out.exists()


def test_a_controller_that_cannot_be_built_gives_failure_rows(tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    shutil.copy(SYNTHESIZED_DIR / "hinf.npz", bad.with_suffix(".npz"))
    (tmp_path / "bad.json").write_text(json.dumps({"schema_version": -1}))
    spec = CampaignSpec(shortened("paper", 0.3), (str(bad.with_suffix(".npz")), "pd"), 3,
                        chunk_size=3)
    run_campaign(tmp_path / "mc", spec, progress=False)
    stats = summarize(tmp_path / "mc")["controllers"]
    name = spec.controllers[0]
    assert (stats[name]["failed"], stats[name]["rmse_mean_m"], stats[name]["success_rate"]) == \
        (3, None, 0.0)
    assert stats["pd"]["failed"] == 0
    rows = read_results(tmp_path / "mc").to_pylist()
    assert all("ControllerError" in r["failure"] for r in rows if r["controller"] == name)


class _FailsForOneObstacle(VelocityPD):
    """PD that raises in ``reset`` when it believes the obstacle is at ``centre``."""

    centre: tuple[float, float] = (0.0, 0.0)

    def reset(self, context) -> None:
        if tuple(context.barrier.centre) == self.centre:
            raise RuntimeError("solver failed")
        super().reset(context)


def test_a_run_that_raises_in_the_batch_is_one_failure_row(monkeypatch) -> None:
    chunk = SPEC.chunks()[0]
    belief = SPEC.scenario.realize(chunk.seeds[2]).obstacle_belief
    _FailsForOneObstacle.centre = (float(belief[0]), float(belief[1]))
    monkeypatch.setattr("controllers.registry.make_controller", lambda name: _FailsForOneObstacle())
    rows = run_chunk(chunk)
    assert [r["run"] for r in rows] == [0, 1, 2, 3]
    assert [r["failure"] for r in rows] == [None, None, "RuntimeError: solver failed", None]
    assert rows[2]["rmse_m"] is None and all(r["rmse_m"] is not None for r in rows[:2])
