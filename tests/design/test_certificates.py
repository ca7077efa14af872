"""What each certificate covers (testbed/design/certificates.py), recomputed from stored files.

``dsa_mu_task``'s LTI mu is 0.941 (its sidecar's); with every D constant (Delta_p time-varying
too) its robust-stability bound is 1.0027 and its robust-performance bound 1.409, so neither is
certified against arbitrary time variation; with Delta_p kept LTI (frequency-dependent D) and
constant D on Delta_Theta and Delta_J its robust stability is certified (0.845), its performance
not (1.216). docs/formulation.md, "What each certificate covers".
"""

from __future__ import annotations

import pytest

from conftest import shipped
from controllers.lti.spec import load_lti
from controllers.registry import SYNTHESIZED_DIR
from testbed.design.certificates import ROLES, Certificate, certificate, markdown_table


@pytest.fixture(scope="module")
def task() -> Certificate:
    shipped("dsa_mu_task.npz", "dsa_mu_task.json", "dsa_mu_task.plant.npz")
    return certificate("dsa_mu_task")


def test_dsa_mu_task_lti_mu_is_its_recorded_peak(task: Certificate) -> None:
    meta = load_lti(SYNTHESIZED_DIR / "dsa_mu_task.npz").metadata["synthesis"]
    assert task.lti_mu == pytest.approx(meta["mu_peak"], rel=1e-4)
    assert task.lti_mu == pytest.approx(0.9412, abs=5e-4)
    assert task.lti_rs == pytest.approx(meta["rs_mu_peak"], rel=1e-3)


def test_dsa_mu_task_every_constant_bounds(task: Certificate) -> None:
    """Constant D on every block: RS 1.0027 at 36 rad/s, RP 1.409 (an independent recomputation)."""
    assert task.every_rs == pytest.approx(1.0027, abs=1e-3)
    assert task.every_rp == pytest.approx(1.409, abs=2e-3)


def test_dsa_mu_task_time_varying_bounds_and_verdicts(task: Certificate) -> None:
    """Constant D on the time-varying blocks only, frequency-dependent D on Delta_p."""
    assert task.roles.names[task.roles.time_varying[0]] == "Delta_Theta"
    assert task.tv_rs == pytest.approx(0.845, abs=2e-3)
    assert task.tv_rp == pytest.approx(1.216, abs=3e-3)
    # each bound can only grow as scalings are held constant (search tolerance 1e-4)
    assert task.lti_rs <= task.tv_rs * (1 + 1e-4) <= task.every_rs * (1 + 2e-4)
    assert task.lti_mu <= task.tv_rp * (1 + 1e-4) <= task.every_rp * (1 + 2e-4)
    assert task.every_rs >= task.lti_mu  # the brief's check: RS against TV >= LTI mu
    assert task.verdict_rs.startswith("robust stability: certified below 1")
    assert task.verdict_rp.startswith("robust performance: not certified")


def test_table_names_every_block_role(task: Certificate) -> None:
    table = markdown_table([task])
    assert "| `dsa_mu_task` | Delta_p, **Delta_Theta**, **Delta_J** |" in table
    assert "RS certified, RP not" in table


def test_dsa_mu_tv_is_certified_against_time_varying_blocks() -> None:
    """The design made for it: the sidecar's time-varying bounds, recomputed without Delta_p's."""
    shipped("dsa_mu_tv.npz", "dsa_mu_tv.json", "dsa_mu_tv.plant.npz")
    meta = load_lti(SYNTHESIZED_DIR / "dsa_mu_tv.npz").metadata["synthesis"]
    fresh = certificate("dsa_mu_tv", every_constant=False)
    assert ROLES["dsa_mu_tv"] == ROLES["dsa_mu_task"]
    recorded = meta["time_varying_certificate"]
    assert fresh.tv_rs == pytest.approx(recorded["tv_rs"], rel=1e-4)
    assert fresh.tv_rp == pytest.approx(recorded["tv_rp"], rel=1e-4)
    assert fresh.tv_rs < 1.0 and recorded["every_rs"] < 1.0


def test_the_robustness_report_states_both_certificates(task: Certificate) -> None:
    """robustness.md: the LTI mu of Table III and, beside it, the time-varying bounds."""
    from testbed.design.certificates import as_dict, from_dict
    from testbed.study.robustness.tables import markdown

    data = as_dict(task)
    assert from_dict(data) == task
    row = {"design": "dsa_mu_task", "hinf_norm_Tzw": 1.0, "mu_upper_peak": task.lti_mu,
           "mu_lower_peak": 0.9, "rs_mu_peak": task.lti_rs, "robust_stability": True,
           "common_mu_peak": None, "common_rs_mu_peak": None, "certificate": data}
    text = markdown([row], 0.9)
    assert "## What each certificate covers" in text
    assert "frozen (LTI) blocks only" in text
    assert f"| {task.tv_rs:.4f} | {task.tv_rp:.4f} |" in text and "RS certified, RP not" in text
    assert "## What each certificate covers" not in markdown([{**row, "certificate": None}],
                                                              0.9)
