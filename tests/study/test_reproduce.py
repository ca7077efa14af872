"""``reproduce --runs 20 --quick``: every figure, video and table is written, the report links only
files that exist, each figure's data is the data of the metrics JSON it came from, the videos
decode, and the same seeds give the same numbers.

One quick reproduction (about 70-90 s on 2 shared cores) is made once per test session by
:func:`quick_reproduction` and shared with ``test_report_browser.py``.
"""

from __future__ import annotations

import argparse
import atexit
import json
import math
import re
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import require_files
from testbed.campaign import read_results
from testbed.cli import main
from testbed.cli.arguments import parse_size
from testbed.cli.reproduce import add_command, config_from_args
from testbed.errors import ReproduceError
from testbed.study.report import export_reference
from testbed.study.reproduce.pipeline import QUICK_DURATION_S, Reproduction, reproduce

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "docs" / "reference-report"
FIGURES = ("matched_safety", "fig2_paths", "fig3_safe_set", "fig7_barrier", "fig8_mu_bounds",
           "fig9_torque", "fig10_tracking_error", "mc_histograms")
TABLES = ("matched", "ledger", "falsification", "regime_map", "table2", "table3", "table4",
          "table5", "table5_paper", "scenarios")
QUICK_ARGS = ("--runs", "20", "--quick", "--no-progress")
_CACHE: dict[str, Reproduction] = {}


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_command(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def _run(out: Path, *extra: str) -> Reproduction:
    return reproduce(config_from_args(_parse(["reproduce", "--out", str(out), *extra])))


def quick_reproduction() -> Reproduction:
    """The session's ``reproduce --runs 20 --quick`` (made on first use, in a temp dir)."""
    if "quick" not in _CACHE:
        out = Path(tempfile.mkdtemp(prefix="reproduce-quick-"))
        atexit.register(shutil.rmtree, out, ignore_errors=True)
        _CACHE["quick"] = _run(out, *QUICK_ARGS)
    return _CACHE["quick"]


class _Refs(HTMLParser):
    """Every src / href in a page."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.refs += [(tag, v) for k, v in attrs if k in ("src", "href") and v]


def html_refs(page: Path) -> list[tuple[str, str]]:
    """(tag, reference) of every src and href of an HTML file."""
    parser = _Refs()
    parser.feed(page.read_text())
    return parser.refs


def missing_references(report: Path) -> list[str]:
    """References of ``index.html`` and ``README.md`` to files that do not exist."""
    refs = [r for _, r in html_refs(report / "index.html")]
    refs += re.findall(r"\]\(([^)\s]+)\)", (report / "README.md").read_text())
    local = [r for r in refs if not re.match(r"[a-z]+:", r) and not r.startswith("#")]
    assert local, "the report references no file at all"
    return [r for r in local if not (report / r).is_file()]


@pytest.fixture(scope="module")
def quick() -> Reproduction:
    return quick_reproduction()


def _comparison(rep: Reproduction) -> dict[str, Any]:
    return json.loads((rep.config.out / "comparison" / "comparison.json").read_text())


def test_every_figure_video_and_table_is_written(quick: Reproduction) -> None:
    out = quick.config.out
    assert set(quick.figures) == set(FIGURES)
    for name in FIGURES:
        for ext in ("png", "svg"):
            path = out / "figures" / f"{name}.{ext}"
            assert path.stat().st_size > 1000, path
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in quick.controllers:
        assert (out / "videos" / f"{quick.scenario.name}_{name}.mp4").stat().st_size > 1000
    assert (out / "videos" / f"{quick.scenario.name}_side_by_side.mp4").stat().st_size > 1000
    for rel in ("comparison/comparison.md", "comparison/comparison.json",
                "robustness/robustness.md", "robustness/robustness.json", "numbers.json",
                "reproduce.json", "report.json", "formulation.md", "figures/metrics.json",
                "matched/matched.md", "matched/matched.json", "matched/matched.png",
                "falsification/dsa_mu_task/worst.toml"):
        assert (out / rel).stat().st_size > 100, rel
    context = json.loads((out / "report.json").read_text())
    by_id = {t["id"]: t for t in context["tables"]}
    page, readme = (out / "index.html").read_text(), (out / "README.md").read_text()
    for tid in TABLES:
        assert by_id[tid]["rows"], tid
        assert f'id="{tid}"' in page and f"## {by_id[tid]['title']}" in readme
    assert len(by_id["table2"]["rows"]) == len(quick.controllers)
    assert len(by_id["scenarios"]["rows"]) == 5 * len(quick.controllers)
    assert len(by_id["ledger"]["rows"]) == len(_comparison(quick)["ledger"])
    for key in ("stages_s", "versions", "machine"):
        assert context[key]
    for stage in ("synthesis", "scenarios", "matched", "falsification", "theorems", "comparison",
                  "regimes",
                  "analysis", "videos", "figures", "report", "total"):
        assert context["stages_s"][stage] >= 0.0
    for dep in ("mujoco", "numpy", "control", "matplotlib", "pillow"):
        assert context["versions"][dep] not in ("", "not installed"), dep
    assert "QUICK MODE" in page and "Scenario definition" in page
    # The answer, the decisive table and its figure open the report.
    assert page.index("The answer.") < page.index('id="matched"') < page.index(
        'id="matched_safety"') < page.index('id="ledger"')
    assert readme.index("**The answer.**") < readme.index("## Matched safety")
    assert any(e["source"] == "at matched safety" and e["verdict"] != "not comparable"
               for e in _comparison(quick)["ledger"])
    theorems = [e for e in _comparison(quick)["ledger"] if e["claim"].startswith("Theorem")]
    assert theorems and all(e["ours"] for e in theorems)


def test_report_references_only_files_that_exist(quick: Reproduction) -> None:
    out = quick.config.out
    assert missing_references(out) == []
    refs = html_refs(out / "index.html")
    assert sorted(r for t, r in refs if t == "img") == sorted(
        f"figures/{n}.png" for n in FIGURES)
    assert len([r for t, r in refs if t == "video"]) == len(quick.controllers) + 1


def test_text_is_escaped(quick: Reproduction) -> None:
    page = (quick.config.out / "index.html").read_text()
    assert "<script" not in page.lower()
    # the ledger has "||T_zw||" and "->"; the formulation has "<" and ">" in equations
    assert "-&gt;" in page and "&lt;" in page
    body = re.sub(r"<[^>]*>", "", page)
    assert "<" not in body and ">" not in body


def test_figure_data_matches_the_metrics_json(quick: Reproduction) -> None:
    out = quick.config.out
    single = _comparison(quick)["single"]
    shown = json.loads((out / "figures" / "metrics.json").read_text())
    for name in quick.controllers:
        # the runs the figures show are the comparison's seeded runs (MPC's warm-started QP
        # solver may differ in the last bits between two runs of one seed: rel 1e-9)
        for key in ("rmse_m", "max_error_m", "min_h_m", "min_clearance_m", "tv_u"):
            assert shown[name][key] == pytest.approx(single[name][key], rel=1e-9), (name, key)
        # and the plotted data is exactly the data of figures/metrics.json
        h = quick.figures["fig7_barrier"]["data"][name]
        assert float(np.min(h["h_m"])) == shown[name]["min_h_m"] == h["min_h_m"]
        err = quick.figures["fig10_tracking_error"]["data"][name]["error_m"]
        assert math.isclose(float(np.sqrt(np.mean(err**2))), shown[name]["rmse_m"],
                            rel_tol=1e-12)
        assert float(np.max(err)) == shown[name]["max_error_m"]
        clear = quick.figures["fig9_torque"]["data"][name]["clearance_m"]
        assert float(np.min(clear)) == shown[name]["min_clearance_m"]
        assert len(err) == round(QUICK_DURATION_S / 1e-3)
    paths = quick.figures["fig2_paths"]["data"]
    for name in ("dsa_mu", "mu_cbf", "mu"):
        h = quick.figures["fig7_barrier"]["data"][name]
        assert paths[name]["t_min_h_s"] == float(h["t_s"][int(np.argmin(h["h_m"]))])
        assert len(paths[name]["p_e_m"]) == len(h["h_m"])
    robustness = json.loads((out / "robustness" / "robustness.json").read_text())
    mu = quick.figures["fig8_mu_bounds"]["data"]
    for row in robustness["designs"]:
        np.testing.assert_array_equal(mu[row["design"]]["mu_upper"], row["mu_upper"])
        assert float(np.max(mu[row["design"]]["mu_upper"])) == pytest.approx(
            row["mu_upper_peak"], rel=1e-9)
    rows = read_results(out / "comparison" / "montecarlo_20").to_pylist()
    table_v = _comparison(quick)["table_v"]
    hist = quick.figures["mc_histograms"]["data"]
    for name in quick.controllers:
        mine = [r["rmse_m"] for r in rows if r["controller"] == name]
        assert hist[name]["n_runs"] == len(mine) == 20
        np.testing.assert_array_equal(hist[name]["rmse_m"], mine)
        assert float(np.mean(hist[name]["rmse_m"])) == pytest.approx(
            table_v[name]["rmse_mean_m"], rel=1e-12)
        assert float(np.min(hist[name]["min_clearance_m"])) == table_v[name][
            "min_clearance_min_m"]


def test_videos_decode_with_the_expected_frames_and_size(quick: Reproduction) -> None:
    from testbed.media.render import read_mp4

    steps, stride = round(QUICK_DURATION_S / 1e-3), round(1 / (10 * 1e-3))
    frames = math.ceil(steps / stride)  # 25
    out = quick.config.out
    for name, info in quick.videos.items():
        video = read_mp4(out / info["path"]).frames
        width, height = (480, 156) if name == "side_by_side" else (160, 120)
        assert video.shape == (frames, height, width, 3), name
        assert info["n_frames"] == frames and (info["width"], info["height"]) == (width, height)
        assert video.std() > 5.0, f"{name}: a flat video"


def _shared(a: dict[str, Any], b: dict[str, Any], names: tuple[str, ...]) -> None:
    for name in names:
        for sc in a["scenarios"]:
            assert a["scenarios"][sc][name] == b["scenarios"][sc][name], (sc, name)
        for key in ("single", "uncertainty_free", "robustness", "table_v"):
            assert a["comparison"][key][name] == b["comparison"][key][name], (key, name)
        assert a["run_metrics"][name] == b["run_metrics"][name]
        for fig in ("fig7_min_plotted_h_m", "fig10_error_rms_max_m", "mc_rmse_mean_m"):
            assert a["figures"][fig][name] == b["figures"][fig][name], (fig, name)
    assert a["robustness"] == b["robustness"]
    assert a["robustness_curves_sha256"] == b["robustness_curves_sha256"]


def test_same_seeds_give_the_same_numbers(quick: Reproduction, tmp_path: Path) -> None:
    """A second quick reproduction (three controllers, no MPC, to stay fast): same numbers."""
    names = ("mu", "mu_cbf", "dsa_mu")
    again = _run(tmp_path / "again", *QUICK_ARGS, "--controllers", ",".join(names))
    a = json.loads((quick.config.out / "numbers.json").read_text())
    b = json.loads((again.config.out / "numbers.json").read_text())
    _shared(a, b, names)
    rows = [[{k: v for k, v in r.items() if not k.startswith("cpu")}
             for r in read_results(rep.config.out / "comparison" / "montecarlo_20").to_pylist()
             if r["controller"] in names] for rep in (quick, again)]
    assert rows[0] == rows[1]


@pytest.mark.slow
def test_a_second_whole_reproduction_writes_identical_numbers(quick: Reproduction,
                                                              tmp_path: Path) -> None:
    again = _run(tmp_path / "again", *QUICK_ARGS)
    a, b = (json.loads((rep.config.out / "numbers.json").read_text()) for rep in (quick, again))
    a.pop("mc_rows_sha256"), b.pop("mc_rows_sha256")  # MPC rows: last bits (see above)
    assert_same(a, b)


#: MPC on ``saturation`` (5/4/3 N m): the saturated loop amplifies the QP solver's last-bit
#: differences between two processes to ~0.1 % (effort), so it is left out of the identity.
_UNREPRODUCIBLE = ("/scenarios/saturation/mpc",)


def assert_same(a: Any, b: Any) -> None:
    """Equal, exactly, except MPC's floats: rel 1e-6 / abs 1e-8. Its warm-started QP solver
    is not bit-reproducible across processes (last bits, amplified in TV(u) and in
    differences such as the degradation)."""
    bad: list[str] = []

    def walk(x: Any, y: Any, where: str) -> None:
        if isinstance(x, dict) and isinstance(y, dict) and x.keys() == y.keys():
            for k in x:
                walk(x[k], y[k], f"{where}/{k}")
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{where}[{i}]")
        elif where.startswith(_UNREPRODUCIBLE):
            return
        elif isinstance(x, float) and "mpc" in where:
            if y != pytest.approx(x, rel=1e-6, abs=1e-8, nan_ok=True):
                bad.append(f"{where}: {x!r} != {y!r}")
        elif x != y:
            bad.append(f"{where}: {x!r} != {y!r}")

    walk(a, b, "")
    assert not bad, "\n".join(bad)


def test_export_leaves_out_videos_and_svgs(quick: Reproduction, tmp_path: Path) -> None:
    dst = tmp_path / "ref"
    export_reference(quick.config.out, dst)
    assert not list(dst.rglob("*.mp4")) and not list(dst.rglob("*.svg"))
    assert missing_references(dst) == []
    page = (dst / "index.html").read_text()
    assert "<video" not in page and "Videos are not part of this copy" in page
    assert page.count("<img ") == len(FIGURES)


def test_committed_reference_report_is_small_and_complete() -> None:
    """docs/reference-report/ is committed (README, docs/report.md): missing, this fails."""
    require_files(REFERENCE, "index.html", "numbers.json")
    files = [p for p in REFERENCE.rglob("*") if p.is_file()]
    # 2.6 MB with the matched study (its matched.json, every knob value tried: 0.3 MB)
    assert sum(p.stat().st_size for p in files) < 3.0e6
    assert not [p for p in files if p.suffix in (".mp4", ".svg", ".parquet")]
    assert missing_references(REFERENCE) == []
    assert "QUICK MODE" not in (REFERENCE / "index.html").read_text()


@pytest.mark.parametrize(("text", "ok"), [("640x480", (640, 480)), ("160X120", (160, 120)),
                                          ("641x480", None), ("640", None), ("ax480", None),
                                          ("8x8", None)])
def test_size_option(text: str, ok: tuple[int, int] | None) -> None:
    if ok is None:
        with pytest.raises(argparse.ArgumentTypeError, match="size must be"):
            parse_size(text)
    else:
        assert parse_size(text) == ok


@pytest.mark.parametrize(("argv", "message"), [
    (["--controllers", "ctc,nope"], "nope"),
    (["--runs", "1"], "--runs must be >= 2"),
    (["--seed", "-1"], "--seed must be a non-negative"),
])
def test_bad_options_fail_before_anything_runs(tmp_path: Path, capsys: Any, argv: list[str],
                                               message: str) -> None:
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out), "--quick", "--no-progress", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_reproduce_error_is_a_value_error() -> None:
    assert issubclass(ReproduceError, ValueError)
