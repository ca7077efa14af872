"""Table III and Fig. 8: robustness of every stored design, and the safety-margin prediction.

For each design, on the model it was certified on (``NAME.plant.npz``):
- ||T_zw||_inf: ab13dd norm of the nominal closed loop from performance inputs to outputs;
- mu upper/lower peaks over the design's own Delta (fresh ``mussv`` on N = F_l(P, K));
- robust stability: the mu upper bound over the uncertainty blocks alone stays < 1.
Every design is also analysed on one common model, the classical-mu plant (Delta_p and the
tracking performance), so the numbers can be compared across designs; ``dsa_mu`` and
``dsa_mu_task`` enter it with their safety input at zero (the inactive mode). The cascaded
mu + CBF design has no row of its own: its linear part *is* ``mu`` and the CBF-QP filter is a
nonlinear, state-dependent projection that mu analysis does not cover.

The safety-margin prediction of a barrier-aware design: in the active zone, with plant q' ~= u,
u = -K_e q + K_s n_q (sigma - g^T q) balances when g^T q = alpha sigma,
alpha = g^T (K_e + K_s n_q g^T)^-1 K_s n_q (K at s = j w), hence
min h ~= alpha h_act - (1 - alpha) depth. It is given at DC and at the obstacle-arc frequency.

:func:`robustness` computes all of it; the study writes it as ``robustness.md``,
``robustness.json`` and ``mu_bounds.png`` (:func:`testbed.study.robustness.analyze`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.lti.spec import load_lti
from controllers.registry import SYNTHESIZED_DIR
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import hinf_norm
from testbed.design.certificates import ROLES, as_dict, certificate
from testbed.design.stored import analysis_file, load_analysis
from testbed.design.velocity.designs import DESIGNS

#: The paper's Table III: ||T_zw||_inf, mu peak, robust stability.
PAPER_TABLE_III: dict[str, tuple[float, float, str]] = {
    "mu": (1.19, 0.82, "Yes"),
    "mu_cbf": (0.96, 0.74, "Yes"),
    "dsa_mu": (0.74, 0.63, "Yes"),
}
#: Frequency grid of the analysis [rad/s].
GRID = np.logspace(-2, 4, 400)


def _perf_channels(blk: list[list[int]]) -> tuple[int, int]:
    """Numbers of uncertainty inputs and outputs (all blocks but the last, performance one)."""
    rows = [r if r[1] else [abs(r[0]), abs(r[0])] for r in blk[:-1]]
    return sum(r[0] for r in rows), sum(r[1] for r in rows)


def _files_key(directory: Path, *names: str) -> tuple[tuple[str, int, int], ...]:
    """What a design's analysis rests on: its stored files, by path, size and mtime [ns]."""
    out = []
    for name in names:
        for path in (analysis_file(directory, name), Path(directory) / f"{name}.npz"):
            st = path.stat() if path.is_file() else None
            out.append((str(path), st.st_size if st else -1, st.st_mtime_ns if st else -1))
    return tuple(out)


def _cached(compute: Callable[[str, Path], dict[str, Any]], key: tuple[Any, ...], name: str,
            directory: Path) -> dict[str, Any]:
    """``compute(name, directory)`` once per ``key`` in this process; a deep copy each call.

    The comparison and the analysis stage of ``reproduce`` analyse the same stored designs;
    a design's files changed in between (a new synthesis) change the key.
    """
    if key not in _CACHE:
        _CACHE[key] = compute(name, directory)
    return copy.deepcopy(_CACHE[key])


_CACHE: dict[tuple[Any, ...], dict[str, Any]] = {}


def design_robustness(name: str, directory: Path = SYNTHESIZED_DIR) -> dict[str, Any]:
    """Table III row of one design on its own certified model (computed once per files)."""
    directory = Path(directory)
    return _cached(_design_robustness, ("own", _files_key(directory, name)), name, directory)


def _design_robustness(name: str, directory: Path) -> dict[str, Any]:
    stored = load_analysis(directory, name)
    n_sys: ct.StateSpace = stored["N"]
    blk = stored["blk"]
    resp = freqresp_batch(n_sys, GRID)
    full = mussv(n_sys, blk, omega=GRID)
    n_w, n_z = _perf_channels(blk)
    perf = n_sys[n_z:, n_w:] if n_w else n_sys
    row: dict[str, Any] = {
        "design": name,
        "hinf_norm_Tzw": float(hinf_norm(perf)[0]),
        "mu_upper_peak": float(full.peak),
        "mu_lower_peak": float(np.max(full.lower)),
        "mu_peak_omega": float(full.peak_omega or 0.0),
        "mu_upper": np.asarray(full.upper).tolist(),
        "mu_lower": np.asarray(full.lower).tolist(),
    }
    if n_w:
        rs = mussv(resp[:, :n_z, :n_w], blk[:-1], lower=False)
        row["rs_mu_peak"] = float(rs.peak)
        row["robust_stability"] = bool(rs.peak < 1.0)
    else:
        row["rs_mu_peak"] = None
        row["robust_stability"] = None  # no uncertainty in the design model
    return row


def common_robustness(name: str, directory: Path = SYNTHESIZED_DIR) -> dict[str, float]:
    """Mu of a design's tracking part on the classical-mu model (computed once per files)."""
    directory = Path(directory)
    return _cached(_common_robustness, ("common", _files_key(directory, name, "mu")), name,
                   directory)


def _common_robustness(name: str, directory: Path) -> dict[str, float]:
    """Mu of a design's tracking part on the classical-mu model (Delta_p + tracking)."""
    common = load_analysis(directory, "mu")
    p: ct.StateSpace = common["P"]
    nmeas, ncon = int(common["nmeas"]), int(common["ncon"])  # 3, 3; at the torque level 6, 3
    k = load_analysis(directory, name)["K"]
    if k.ninputs > nmeas:
        k = k[:, :nmeas]  # safety input at zero: the inactive mode
    n_sys = p.lft(k, nu=ncon, ny=nmeas)
    resp = freqresp_batch(n_sys, GRID)
    blk = common["blk"]
    n_w, n_z = _perf_channels(blk)
    return {
        "common_mu_peak": float(mussv(resp, blk, lower=False).peak),
        "common_rs_mu_peak": float(mussv(resp[:, :n_z, :n_w], blk[:-1], lower=False).peak),
    }


def safety_margin_prediction(name: str, depth_m: float, arc_s: float,
                             directory: Path = SYNTHESIZED_DIR) -> dict[str, float] | None:
    """Safety gain ratio alpha and the predicted min h (None without a safety input)."""
    spec = load_lti(directory / f"{name}.npz")
    if "safety_signal" not in spec.inputs:
        return None
    meta = spec.metadata["synthesis"]
    g = np.asarray(meta["barrier"]["gradient"])
    n_q = np.asarray(meta["barrier"]["direction"])
    h_act = float(spec.input_params["safety_signal"]["activation_m"])
    k = load_analysis(directory, name)["K"]
    out: dict[str, float] = {"activation_m": h_act}
    for label, w in (("dc", 1e-6), ("arc", np.pi / arc_s)):
        kw = freqresp_batch(k, np.array([w]))[0]
        k_e, k_s = kw[:, :3], kw[:, 3:]
        alpha = g @ np.linalg.solve(k_e + k_s @ np.outer(n_q, g), k_s @ n_q)
        a = float(np.real(alpha)) if label == "dc" else float(np.abs(alpha))
        out[f"alpha_{label}"] = a
        out[f"predicted_min_h_{label}_m"] = a * h_act - (1 - a) * depth_m
    return out


def robustness(names: tuple[str, ...] = DESIGNS, directory: Path = SYNTHESIZED_DIR,
               measure: bool = True, certify: bool = True) -> dict[str, Any]:
    """Table III, Fig. 8 and the safety-margin prediction of every design in ``names``.

    Parameters
    ----------
    names : tuple of str
        Stored designs (``directory/NAME.npz`` and its analysis files).
    directory : Path
        Where the designs are stored.
    measure : bool
        Also simulate each design on ``paper``, seed 0, for the measured min h [m].
    certify : bool
        Also give each safety-aware design's certificates against frozen and time-varying
        blocks (:mod:`testbed.design.certificates`, constant D on the time-varying blocks).

    Returns
    -------
    dict
        ``omega`` (the frequency grid [rad/s]), ``designs`` (one row per design: the
        :func:`design_robustness` and :func:`common_robustness` entries, its
        ``safety_prediction`` where it has a safety input, ``measured_min_h_m``,
        ``certificate`` where it has block roles: :func:`~testbed.design.certificates.as_dict`),
        ``paper_table_iii`` and ``obstacle_arc_s`` (time the reference spends inside the
        barrier [s]). The study writes it (:func:`testbed.study.robustness.analyze`).

    """
    from testbed.arm.kinematics import Barrier
    from testbed.arm.reference import sample_trajectory
    from testbed.scenarios import SCENARIOS

    scenario = SCENARIOS.get("paper")
    traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
    h_ref = Barrier(scenario.obstacle_centre).h(traj.q)
    arc_s = float(np.sum(h_ref < 0) * 1e-3)
    rows = []
    for name in names:
        row = design_robustness(name, directory)
        row.update(common_robustness(name, directory))
        pred = safety_margin_prediction(name, scenario.obstacle.intrusion_m, arc_s, directory)
        if pred:
            row["safety_prediction"] = pred
        if certify and name in ROLES:
            row["certificate"] = as_dict(certificate(name, directory, every_constant=False))
        if measure:
            from controllers.registry import make_controller
            from testbed.runner import simulate

            row["measured_min_h_m"] = simulate(scenario, make_controller(name), 0).metrics[
                "min_h_m"]
        rows.append(row)
    return {"omega": GRID.tolist(), "designs": rows, "paper_table_iii": PAPER_TABLE_III,
            "obstacle_arc_s": arc_s}
