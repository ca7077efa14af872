"""One safety knob per safety-aware controller: it moves the clearance the way it says."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from controllers.baselines import VelocityPD
from controllers.knobs import knob_name, margin_of, with_margin
from controllers.registry import make_controller
from testbed.errors import ControllerError
from testbed.runner import simulate


@pytest.mark.parametrize("name,knob", [("dsa_mu", "h_act"), ("pd_repulsive", "h_act"),
                                       ("pd_cbf", "d_m"), ("mu_cbf", "d_m"), ("mpc", "d_m"),
                                       ("ctc_hocbf", "d_m"), ("mu", None), ("ctc", None)])
def test_each_controller_names_its_knob(name: str, knob: str | None) -> None:
    controller = make_controller(name)
    assert knob_name(controller) == knob
    if knob is None:
        assert margin_of(controller) is None
        with pytest.raises(ControllerError, match="no safety knob"):
            with_margin(controller, 0.01)
    else:
        moved = with_margin(controller, 0.0234)
        assert margin_of(moved) == 0.0234 and margin_of(controller) != 0.0234  # a copy
        assert type(moved) is type(controller) and moved.name == controller.name


def test_a_cbf_margin_is_the_clearance_it_keeps_on_the_nominal_plant() -> None:
    """Nominal plant, exact belief: h >= d_m is forward invariant up to the servo's lag."""
    scenario = shortened("nominal", 2.6)
    for d_m in (0.0, 0.01, 0.02):
        min_h = simulate(scenario, with_margin(make_controller("pd_cbf"), d_m), 0).metrics[
            "min_h_m"]
        assert d_m - 1e-3 <= min_h <= d_m + 2e-3, (d_m, min_h)


@pytest.mark.parametrize("name", ["dsa_mu", "pd_repulsive"])
def test_a_larger_activation_gives_way_earlier_and_more(name: str) -> None:
    scenario = shortened("nominal", 2.6)
    base = make_controller(name)
    min_h = [simulate(scenario, with_margin(base, m), 0).metrics["min_h_m"]
             for m in (0.02, 0.03, 0.05)]
    assert np.all(np.diff(min_h) > 0), min_h


def test_bad_margins_are_refused() -> None:
    with pytest.raises(ControllerError, match="h_act must be a finite number > 0"):
        with_margin(make_controller("dsa_mu"), 0.0)
    with pytest.raises(ControllerError, match="d_m must be a finite number >= 0"):
        with_margin(make_controller("pd_cbf"), float("nan"))
    with pytest.raises(ControllerError, match="no safety knob"):
        with_margin(VelocityPD(), 0.01)


def test_name_at_margin_is_the_controller_with_its_knob_set() -> None:
    at = make_controller("mu_cbf@0.0175")
    assert knob_name(at) == "d_m" and margin_of(at) == 0.0175
    assert margin_of(make_controller("dsa_mu_task@0.0225")) == 0.0225
    with pytest.raises(ControllerError, match="after '@' comes the safety knob in metres"):
        make_controller("mu_cbf@two")
    with pytest.raises(ControllerError, match="mu has no safety knob"):
        make_controller("mu@0.02")


def test_the_high_order_cbf_margin_is_the_clearance_it_keeps_on_the_nominal_plant() -> None:
    """`ctc_hocbf` on the torque-level `nominal` twin, exact belief: min h = d_m - 1.4 mm.

    Measured: d_m 0 / 5 / 10 / 20 mm -> min h -1.36 / 3.62 / 8.61 / 18.59 mm: the same
    1.4 mm undershoot at every margin (the class-K terms act on the held 1 ms torque).
    """
    from testbed.scenarios.resolve import resolve_scenario

    scenario = resolve_scenario("nominal", sets=["actuation.level=torque", "duration=2.6"])
    for d_m in (0.005, 0.02):
        min_h = simulate(scenario, make_controller(f"ctc_hocbf@{d_m}"), 0).metrics["min_h_m"]
        assert d_m - 2e-3 <= min_h <= d_m - 1e-3, (d_m, min_h)
