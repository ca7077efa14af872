"""The campaign's files: flipped bits are caught, a deleted campaign.json is rebuilt."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from conftest import campaign_rows, shortened
from testbed.campaign import CampaignSpec, read_results, run_campaign, summarize
from testbed.cli import main as cli_main
from testbed.errors import ResultsFileError

SPEC = CampaignSpec(shortened("paper", 0.3), ("pd", "ctc"), 8, seed=7, chunk_size=4)




@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    run_campaign(out, SPEC, progress=False)
    return out


def _flip(path: Path, bit: int) -> bytes:
    data = bytearray(path.read_bytes())
    data[bit // 8] ^= 1 << (bit % 8)
    path.write_bytes(bytes(data))
    return bytes(data)


def test_every_flipped_bit_is_detected(reference: Path, tmp_path: Path) -> None:
    """With campaign.json: always (the file's sha256). Without it, no flip changes a value
    silently: the file fails its page checksums or digest, or reads back the same rows."""
    out = tmp_path / "mc"
    shutil.copytree(reference, out)
    victim = out / "results" / "c01-00001.parquet"
    original, rows = victim.read_bytes(), read_results(out).to_pylist()
    bits = range(8 * 4, 8 * (len(original) - 8), 8 * len(original) // 150 + 3)  # ~150 spread
    for bit in bits:
        _flip(victim, bit)
        with pytest.raises(ResultsFileError, match="c01-00001.parquet fails its checksum"):
            read_results(out)
        victim.write_bytes(original)
    manifest = (out / "campaign.json").read_bytes()
    (out / "campaign.json").unlink()
    silent = 0
    for bit in bits:
        _flip(victim, bit)
        try:
            silent += read_results(out).to_pylist() != rows
        except ResultsFileError:
            pass
        victim.write_bytes(original)
    assert silent == 0, f"{silent} flips changed values undetected"
    (out / "campaign.json").write_bytes(manifest)


def test_a_flipped_bit_is_one_line_for_summarize_and_quarantined_by_resume(
        reference: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    shutil.copytree(reference, out)
    victim = out / "results" / "c00-00001.parquet"
    damaged = _flip(victim, 8 * (victim.stat().st_size // 3))
    assert cli_main(["summarize", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "fails its checksum" in err and "--resume" in err
    report = run_campaign(out, resume=True, progress=False, warn=lambda m: None)
    assert report.rows_written == 4
    assert (out / "quarantine" / "c00-00001.parquet").read_bytes() == damaged
    assert campaign_rows(out) == campaign_rows(reference)


def test_a_deleted_manifest_is_rebuilt_by_summarize_and_resume(reference: Path,
                                                                tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc"
    shutil.copytree(reference, out)
    stored = json.loads((out / "campaign.json").read_text())
    (out / "campaign.json").unlink()
    assert read_results(out).to_pylist() == read_results(reference).to_pylist()  # in memory
    assert not (out / "campaign.json").exists()
    assert cli_main(["summarize", str(out)]) == 0
    assert "campaign.json was missing; rebuilt it from 4 results files" in capsys.readouterr().err
    assert json.loads((out / "campaign.json").read_text()) == stored
    # A partial campaign without its manifest: --resume rebuilds it and runs the rest.
    (out / "campaign.json").unlink()
    (out / "results" / "c01-00000.parquet").unlink()
    assert cli_main(["montecarlo", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert "campaign.json was missing" in capsys.readouterr().err
    assert campaign_rows(out) == campaign_rows(reference)
    rebuilt = json.loads((out / "campaign.json").read_text())
    assert {k: v for k, v in rebuilt.items() if k != "checksums"} == {
        k: v for k, v in stored.items() if k != "checksums"}
    assert sorted(rebuilt["checksums"]) == sorted(stored["checksums"])
    assert summarize(out)["controllers"]["ctc"]["rows"] == 8
