"""Pinned inputs: a resume refuses changed controllers and scenarios, and works from anywhere."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import campaign_rows, shortened
from controllers.registry import BUILTIN, SYNTHESIZED_DIR
from testbed.campaign import CampaignSpec, LocalExecutor, read_results, run_campaign
from testbed.campaign.pins import controller_pin, package_version
from testbed.cli import main as cli_main
from testbed.errors import CampaignError

ROOT = Path(__file__).resolve().parents[2]




@pytest.fixture
def design(tmp_path: Path) -> Path:
    """A copy of the stored hinf design (NAME.npz + NAME.json) in its own folder."""
    folder = tmp_path / "designs"
    folder.mkdir()
    for suffix in (".npz", ".json"):
        shutil.copy(SYNTHESIZED_DIR / f"hinf{suffix}", folder / f"ctrl{suffix}")
    return folder / "ctrl.npz"


def _spec(controllers: tuple[str, ...], runs: int = 6) -> CampaignSpec:
    return CampaignSpec(shortened("paper", 0.3), controllers, runs, seed=3, chunk_size=2)


def test_a_registered_name_pins_the_stored_files_its_factory_loads() -> None:
    mu = controller_pin("mu_cbf")
    assert mu["factory"] == "mu_cbf" and mu["version"] == package_version() != "unknown"
    assert set(mu["files"]) == {"mu.npz", "mu.json"} and "missing" not in mu["files"].values()
    assert set(controller_pin("mpc")["files"]) == {"outer_loop.model.npz"}
    assert set(controller_pin("dsa_mu")["files"]) == {"dsa_mu.npz", "dsa_mu.json"}
    assert controller_pin("pd")["files"] == {} == controller_pin("pd_cbf")["files"]
    assert all(controller_pin(name)["factory"] == name for name in BUILTIN)


def test_stop_then_resume_from_another_directory_gives_every_row_once(
        design: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(design.parent)
    out = tmp_path / "mc"
    spec = _spec(("ctrl.npz", "pd"))

    def stop_after_two(chunk, path) -> None:
        if len(list(path.parent.glob("*.parquet"))) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(out, spec, progress=False, on_chunk=stop_after_two)
    pin = json.loads((out / "campaign.json").read_text())["pins"]["controllers"]["ctrl.npz"]
    assert pin["path"] == str(design) and set(pin["files"]) == {"ctrl.npz", "ctrl.json"}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()  # ctrl.npz does not resolve there; the pinned path does
    resume = subprocess.run([sys.executable, "-m", "testbed", "montecarlo", "--out", str(out),
                             "--resume", "--no-progress"], cwd=elsewhere, capture_output=True,
                            text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert resume.returncode == 0, resume.stderr
    rows = campaign_rows(out)
    assert [(r["controller"], r["run"]) for r in rows] == [
        (c, i) for c in spec.controllers for i in range(6)]
    assert all(r["failure"] is None for r in rows)
    monkeypatch.chdir(design.parent)
    run_campaign(tmp_path / "ref", spec, progress=False)
    assert rows == campaign_rows(tmp_path / "ref")


def test_resume_after_the_controller_file_changed_or_moved_is_refused(
        design: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    run_campaign(out, _spec((str(design),)), progress=False)
    sidecar = design.with_suffix(".json")
    original = sidecar.read_text()
    sidecar.write_text(original.replace("{", '{"edited": true, ', 1))
    with pytest.raises(CampaignError, match=r"ctrl.json content changed"):
        run_campaign(out, resume=True, progress=False)
    assert cli_main(["montecarlo", "--out", str(out), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "ctrl.json content changed" in err
    sidecar.write_text(original)
    assert run_campaign(out, resume=True, progress=False).rows_written == 0  # restored: fine
    design.rename(design.with_name("moved.npz"))
    with pytest.raises(CampaignError, match=r"ctrl.npz is missing"):
        run_campaign(out, resume=True, progress=False)


def test_resume_after_the_scenario_changed_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    run_campaign(out, _spec(("pd",)), progress=False)
    with pytest.raises(CampaignError, match=r"scenario differs in duration_s \(0.3 stored, 0.4"):
        run_campaign(out, CampaignSpec(shortened("paper", 0.4), ("pd",), 6, seed=3,
                                       chunk_size=2), resume=True, progress=False)
    manifest = json.loads((out / "campaign.json").read_text())
    manifest["scenario"]["settle_band_m"] *= 2  # edited by hand: the pinned hash disagrees
    (out / "campaign.json").write_text(json.dumps(manifest))
    with pytest.raises(CampaignError, match="the scenario"):
        run_campaign(out, resume=True, progress=False)


def test_a_controller_file_replaced_while_the_campaign_runs_stops_it(
        design: Path, tmp_path: Path) -> None:
    def replace_file(chunk, path) -> None:
        design.write_bytes(design.read_bytes() + b"\0")

    with pytest.raises(CampaignError, match="ctrl.npz content changed while the campaign ran"):
        run_campaign(tmp_path / "mc", _spec((str(design),)), progress=False,
                     executor=LocalExecutor(1), on_chunk=replace_file)
    assert len(read_results(tmp_path / "mc")) == 2  # the chunk stored before the change


def test_the_code_is_pinned_and_a_resume_by_other_code_is_named(tmp_path: Path,
                                                                 monkeypatch) -> None:
    import testbed.campaign.resume as resume
    from testbed.campaign.pins import code_pin

    out = tmp_path / "mc"
    run_campaign(out, _spec(("pd",)), progress=False)
    stored = json.loads((out / "campaign.json").read_text())
    assert stored["pins"]["code"] == code_pin()
    warnings: list[str] = []
    monkeypatch.setattr(resume, "code_pin", lambda: {"version": "x", "source_sha256": "f" * 64})
    run_campaign(out, resume=True, progress=False, warn=warnings.append)
    assert any("with other code" in w and "ffffffffffff" in w for w in warnings)


def test_a_regime_design_pins_its_files_in_the_regime_folder() -> None:
    from testbed.campaign.pins import controller_pin

    pin = controller_pin("paper_soft/mu")
    assert set(pin["files"]) == {"paper_soft/mu.npz", "paper_soft/mu.json"}
    assert all(len(digest) == 64 for digest in pin["files"].values())
