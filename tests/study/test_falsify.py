"""Falsification: the box, the per-run batch, seeded searches, exact replay, the mu map."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from conftest import shortened
from controllers.baselines import VelocityPD
from testbed.cli import main
from testbed.errors import ScenarioError, TestbedError
from testbed.runner import simulate
from testbed.runner.batched import run_scenarios
from testbed.study.falsify.mu_worst_case import fit_scales, verdict
from testbed.study.falsify.search import check_arguments, run_search
from testbed.study.falsify.section import falsification_html, falsification_section
from testbed.study.falsify.space import SearchSpace

#: `paper` cut just past the obstacle arc (the reference crosses it at t = 2 s).
DURATION = "2.5"


def _short_paper() -> object:
    """`paper` cut to 0.6 s with the disturbance moved into it (as tests/runner/test_batch.py)."""
    base = shortened("paper", 0.6)
    return dataclasses.replace(
        base, disturbance=dataclasses.replace(base.disturbance, start_s=0.1, end_s=0.3))


def test_the_box_names_every_dimension_and_its_nominal_is_the_nominal_draw() -> None:
    space = SearchSpace.of(shortened("paper", 1.0))
    names = [d.name for d in space.dimensions]
    assert names == [f"{f}[{i}]" for f in ("mass_scale", "inertia_scale") for i in range(3)] + [
        "belief_error_m[0]", "belief_error_m[1]", "disturbance_scale"] + [
        f"disturbance_phase[{i}]" for i in range(3)]
    dims = {d.name: d for d in space.dimensions}
    assert (dims["mass_scale[1]"].low, dims["mass_scale[1]"].high) == (0.8, 1.2)
    assert dims["belief_error_m[0]"].high == pytest.approx(3 * 0.005)
    nominal = space.scenario(space.values(space.nominal_unit()), "n")
    real = nominal.realize(0)
    np.testing.assert_array_equal(real.mass_scale, np.ones(3))
    np.testing.assert_array_equal(real.obstacle_belief, real.obstacle_true)
    assert nominal.disturbance == space.base.disturbance
    # nothing to search without spread, belief error or disturbance
    assert SearchSpace.of(shortened("nominal", 1.0)).searched == []


def test_a_batch_of_scenarios_equals_their_single_runs() -> None:
    space = SearchSpace.of(_short_paper())
    rng = np.random.default_rng(3)
    scenarios = [space.scenario(space.values(rng.uniform(size=12)), f"c{i}") for i in range(3)]
    batched = run_scenarios(scenarios, VelocityPD(), [5, 5, 5])
    for s, b in zip(scenarios, batched, strict=True):
        single = simulate(s, VelocityPD(), 5)
        np.testing.assert_array_equal(b.log.q, single.log.q)
        assert b.metrics["min_h_m"] == single.metrics["min_h_m"]
        assert b.metrics["scenario"] == s.name
    other = dataclasses.replace(scenarios[1], duration_s=0.5, settle_window_s=(0.0, 0.5))
    with pytest.raises(ScenarioError, match="outside the per-run fields"):
        run_scenarios([scenarios[0], other], VelocityPD(), [0, 0])


def test_same_seed_gives_the_same_search_and_it_beats_the_nominal_draw() -> None:
    space = SearchSpace.of(shortened("paper", float(DURATION)))
    runs = [run_search(space, "mu", budget=22, seed=s) for s in (4, 4, 5)]
    a, b, c = ([(e.values, e.objective) for e in r.evaluations] for r in runs)
    assert a == b and a != c
    nominal = runs[0].evaluations[0]
    assert nominal.source == "nominal"
    assert len(runs[0].evaluations) == 23  # the nominal draw + the budget
    assert min(e.objective for e in runs[0].evaluations) < nominal.objective < 0


def test_differential_evolution_is_seeded_too() -> None:
    space = SearchSpace.of(shortened("paper", 1.0))
    runs = [run_search(space, "mu", budget=24, optimizer="de", seed=1) for _ in range(2)]
    assert [e.values for e in runs[0].evaluations] == [e.values for e in runs[1].evaluations]
    assert len(runs[0].evaluations) == 25


def test_the_written_toml_replays_the_reported_objective_exactly(tmp_path, capsys) -> None:
    out = tmp_path / "f"
    assert main(["falsify", "--controller", "mu", "--scenario", "paper", "--set",
                 f"duration={DURATION}", "--budget", "11", "--no-mu", "--out", str(out)]) == 0
    data = json.loads((out / "falsify.json").read_text())
    assert data["simulations"] == {"search": 11, "extra": 1, "replay": 1, "monte_carlo": 11}
    assert abs(data["worst"]["batch_minus_replay"]) < 1e-9
    assert main(["run", "--scenario-file", str(out / "worst.toml"), "--controller", "mu",
                 "--out", str(tmp_path / "replay")]) == 0
    replay = json.loads((tmp_path / "replay" / "metrics.json").read_text())
    assert replay["min_h_m"] == data["worst"]["objective"]
    rows = (out / "trace.csv").read_text().splitlines()
    assert len(rows) == 1 + 12 and (out / "convergence.png").stat().st_size > 0
    section = falsification_section([data], {"mu": -0.05})
    assert "| mu |" in section and "-50" in section
    assert "<table>" in falsification_html([data])


@pytest.mark.parametrize("argv, message", [
    (["--budget", "0"], "budget must be an integer >= 1"),
    (["--budget", "100000001"], "budget must be at most 100,000 simulations"),
    (["--budget", "5", "--objective", "speed"], "unknown objective 'speed'"),
    (["--budget", "5", "--optimizer", "pso"], "unknown optimizer 'pso'"),
])
def test_bad_arguments_give_one_line_errors(argv, message, tmp_path, capsys) -> None:
    status = main(["falsify", "--controller", "mu", "--scenario", "paper",
                   "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err.strip()
    assert status == 2 and message in err and len(err.splitlines()) == 1
    with pytest.raises(TestbedError):
        check_arguments(0, "min_h", "cma")


def test_the_mass_fit_recovers_scales_it_can_express() -> None:
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(2, 6, 3, 3)) + 1j * rng.normal(size=(2, 6, 3, 3))
    p_true = np.array([0.1, -0.05, 0.0, 0.2, -0.2, 0.03])
    target = np.einsum("j,jab->ab", p_true, jac[0])
    jac[1] = jac[0]  # the same map at both times: the target is exactly expressible
    p, residual, cosine = fit_scales(jac, target, -0.2 * np.ones(6), 0.2 * np.ones(6))
    np.testing.assert_allclose(p, p_true, atol=1e-9)
    assert residual < 1e-9 and cosine == pytest.approx(1.0)
    clipped, residual, _ = fit_scales(jac, 3 * target, -0.2 * np.ones(6), 0.2 * np.ones(6))
    assert np.all(np.abs(clipped) <= 0.2 + 1e-12) and residual > 0
    own = {"certified": True, "design": "mu", "controller": "mu"}
    assert verdict(own, {"failure": "unstable", "diverged": True})["consistent"] is False
    assert verdict(own, {"failure": None, "diverged": False})["consistent"]
    cascade = own | {"controller": "mu_cbf"}  # the CBF filter is outside the certificate
    assert verdict(cascade, {"failure": "unstable", "diverged": True})["consistent"]


def test_the_mu_worst_delta_of_mu_maps_to_scales_in_the_box() -> None:
    from testbed.study.falsify.mu_worst_case import mu_candidate

    space = SearchSpace.of(shortened("paper", 1.0))
    mapped = mu_candidate(space, "mu_cbf")
    assert mapped is not None and mapped["design"] == "mu" and mapped["certified"]
    assert mapped["delta_norm"] == pytest.approx(1 / mapped["mu_lower_peak"], rel=1e-6)
    assert mapped["mu_lower_peak"] <= mapped["mu_upper_peak"] * (1 + 1e-9)
    assert 0.0 <= mapped["relative_residual"] <= 1.0 + 1e-12
    dims = {d.name: d for d in space.dimensions}
    assert all(dims[n].low - 1e-12 <= v <= dims[n].high + 1e-12
               for n, v in mapped["values"].items())
    assert mu_candidate(space, "ctc") is None  # no certified design


@pytest.mark.slow
def test_it_falsifies_mu_cbf_within_200_simulations() -> None:
    """Issue 15: mu_cbf violates in about 3.4 % of random runs; the search finds h < 0."""
    from testbed.scenarios import SCENARIOS

    search = run_search(SearchSpace.of(SCENARIOS.get("paper")), "mu_cbf", budget=200)
    assert min(e.objective for e in search.evaluations) < 0
