"""The matched-safety frontier: reproducible under a seed, the same seeds for every controller."""

from __future__ import annotations

import json

import pytest

from conftest import shortened
from controllers.knobs import with_margin
from controllers.registry import make_controller
from testbed.runner import simulate
from testbed.study.frontier.ideal import campaign_seeds
from testbed.study.frontier.store import write_frontier
from testbed.study.frontier.sweep import Point, matched, run_frontier, summarize_point

GRIDS = {"h_act": (0.02, 0.04), "d_m": (0.0, 0.02)}


@pytest.fixture(scope="module")
def scenario():
    return shortened("paper", 2.6)  # the obstacle arc is inside 1.5-2.5 s


@pytest.fixture(scope="module")
def frontier(scenario):
    return run_frontier(scenario, ["pd_repulsive", "pd_cbf"], 3, seed=4, grids=GRIDS)


def test_the_frontier_is_reproducible_under_its_seed(scenario, frontier, tmp_path) -> None:
    again = run_frontier(scenario, ["pd_repulsive", "pd_cbf"], 3, seed=4, grids=GRIDS)
    a, _ = write_frontier(frontier, tmp_path / "a")
    b, _ = write_frontier(again, tmp_path / "b")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert (tmp_path / "a" / "frontier.png").stat().st_size > 10_000
    other = run_frontier(scenario, ["pd_cbf"], 3, seed=5, grids=GRIDS)
    assert other.seeds != frontier.seeds


def test_every_controller_sees_the_campaign_seeds(scenario, frontier) -> None:
    assert frontier.seeds == campaign_seeds(scenario, 3, 4)
    assert list(frontier.ideal.seeds) == frontier.seeds
    for name, margin, index in (("pd_repulsive", 0.04, 1), ("pd_cbf", 0.02, 2)):
        point = next(p for p in frontier.curves[name] if p.margin_m == margin)
        run = simulate(scenario, with_margin(make_controller(name), margin),
                       frontier.seeds[index])
        # the batched CBF projects exactly where the single filter's QP agrees to 1e-9 rad/s
        assert point.min_h_runs[index] == pytest.approx(run.metrics["min_h_m"], abs=1e-8)
    assert frontier.curves["pd_repulsive"][0].min_h_runs != frontier.curves["pd_cbf"][0].min_h_runs


def test_more_margin_gives_more_clearance_and_more_error(frontier) -> None:
    for points in frontier.curves.values():
        low, high = points
        assert high.min_h_q001_m > low.min_h_q001_m and high.rmse_m > low.rmse_m


def test_failed_runs_are_violations_and_are_counted_apart() -> None:
    ok = {"rmse_m": 0.01, "min_h_m": 0.002, "safety_violation": False, "failure": None,
          "diverged": False, "max_error_m": 0.02}
    bad = dict(ok, failure="unstable: tracking error", diverged=True, rmse_m=1.2)
    point = summarize_point(0.01, [ok, ok, bad])
    assert (point.runs, point.failed, point.violated) == (3, 1, 0)
    assert point.violation_rate == pytest.approx(1 / 3) and point.rmse_m == 0.01


def test_matched_takes_the_smallest_safe_knob_and_the_ideal_at_that_rate(frontier) -> None:
    rows = {r["controller"]: r for r in matched(frontier, 0.0)}
    for name, points in frontier.curves.items():
        safe = [p for p in points if p.violation_rate == 0]
        chosen = rows[name]["point"]
        assert chosen is (min(safe, key=lambda p: p.margin_m) if safe else None)
        if chosen is not None:
            ideal = rows[name]["ideal"]
            assert ideal["violation_rate"] == 0
            assert rows[name]["ratio_to_ideal"] == pytest.approx(chosen.rmse_m / ideal["rmse_m"])
    assert isinstance(frontier.curves["pd_cbf"][0], Point)


def test_frontier_json_is_an_object_that_loads_back(frontier, tmp_path) -> None:
    write_frontier(frontier, tmp_path)
    data = json.loads((tmp_path / "frontier.json").read_text())
    assert isinstance(data, dict) and data["runs"] == 3
    assert data["curves"]["pd_cbf"][0]["margin_m"] == 0.0


def test_a_stored_sweep_resumes_and_never_mixes_changed_inputs(tmp_path) -> None:
    from testbed.errors import CampaignError

    grids = {"pd_repulsive": (0.03,), "h_act": (0.02,)}
    short = shortened("paper", 0.4)

    def sweep(scenario, runs=2):
        return run_frontier(scenario, ["pd_repulsive"], runs, seed=1, grids=grids,
                            out=tmp_path, workers=1)

    first = sweep(short)
    assert first.curves["pd_repulsive"][0].margin_m == 0.03  # the controller's own grid wins
    (where,) = [p["campaign"] for p in first.provenance.values()]
    assert where.endswith("pd_repulsive@0.03") and first.provenance["pd_repulsive@0.03"]["code"]
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "points").rglob("*.parquet")}
    again = sweep(short)
    assert again.curves == first.curves  # reused, not recomputed:
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "points").rglob("*.parquet")} == stamps
    # The same points on another scenario or another run count are refused, never mixed.
    with pytest.raises(CampaignError, match="scenario|settings"):
        sweep(shortened("paper", 0.5))
    with pytest.raises(CampaignError, match="settings"):
        sweep(short, runs=3)
    in_memory = run_frontier(short, ["pd_repulsive"], 2, seed=1, grids=grids)
    assert in_memory.curves == first.curves and in_memory.provenance == {}


def test_success_is_judged_against_the_ideal_on_the_same_seed() -> None:
    import numpy as np

    from testbed.study.frontier.ideal import IdealStudy
    from testbed.study.frontier.sweep import success_rate_vs_ideal

    ideal = IdealStudy(seeds=np.arange(4), margins_m=np.array([0.01, 0.02]),
                       rmse_m=np.array([[0.010, 0.012]] * 4), window_rmse_m=np.zeros((4, 2)),
                       min_h_m=np.array([[-0.001, 0.001]] * 4),
                       violated=np.array([[True, False]] * 4))
    # Seed by seed: at 1.5 x 12 mm = 18 mm; one too slow, one unsafe, one failed, one fine.
    point = Point(0.02, 4, 1, 1, 0.0, None, None, None, None,
                  min_h_runs=[0.003, 0.002, -0.001, None],
                  rmse_runs=[0.0179, 0.0181, 0.010, None])
    assert success_rate_vs_ideal(point, ideal, 0.0) == pytest.approx(0.25)
    assert success_rate_vs_ideal(point, ideal, 0.0, ratio=2.0) == pytest.approx(0.5)
    no_runs = Point(0.02, 4, 0, 0, 0.0, None, None, None, None)
    assert success_rate_vs_ideal(no_runs, ideal, 0.0) is None


def test_a_stored_frontier_is_read_back_only_for_its_own_scenario(frontier, scenario,
                                                                  tmp_path) -> None:
    from testbed.errors import TestbedError
    from testbed.study.frontier.store import read_frontier

    written, files = write_frontier(frontier, tmp_path)
    assert files["png"].is_file() and files["svg"].is_file()
    back = read_frontier(tmp_path, scenario)
    assert back["matched_zero"][0]["controller"] == written["matched_zero"][0]["controller"]
    with pytest.raises(TestbedError, match="swept on scenario"):
        read_frontier(tmp_path, shortened("paper", 1.0))
    (tmp_path / "frontier.json").write_text("[1, 2]")
    with pytest.raises(TestbedError, match="not a frontier.json"):
        read_frontier(tmp_path)


def test_a_row_at_the_lowest_swept_knob_is_marked(frontier) -> None:
    for row in matched(frontier, 0.0):
        points = frontier.curves[row["controller"]]
        lowest = min(p.margin_m for p in points)
        assert row["at_grid_floor"] == (row["point"] is not None
                                        and row["point"].margin_m == lowest)
