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
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.lti_spec import load_lti
from controllers.registry import SYNTHESIZED_DIR
from controllers.robust.freqresp import freqresp_batch
from controllers.robust.mu import mussv
from controllers.robust.ss_utils import hinf_norm
from testbed.design.designs import DESIGNS, load_analysis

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


def design_robustness(name: str, directory: Path = SYNTHESIZED_DIR) -> dict[str, Any]:
    """Table III row of one design on its own certified model."""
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


def analyze(out_dir: str | Path, names: tuple[str, ...] = DESIGNS,
            directory: Path = SYNTHESIZED_DIR, measure: bool = True) -> dict[str, Any]:
    """Write ``robustness.md``, ``robustness.json`` and ``mu_bounds.png`` under ``out_dir``."""
    from testbed.arm.reference import sample_trajectory
    from testbed.scenarios import SCENARIOS

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario = SCENARIOS.get("paper")
    traj = sample_trajectory(scenario.path, 1e-3, scenario.duration_s)
    from testbed.arm.kinematics import Barrier

    h_ref = Barrier(scenario.obstacle_centre).h(traj.q)
    arc_s = float(np.sum(h_ref < 0) * 1e-3)
    rows = []
    for name in names:
        row = design_robustness(name, directory)
        row.update(common_robustness(name, directory))
        pred = safety_margin_prediction(name, scenario.obstacle.intrusion_m, arc_s, directory)
        if pred:
            row["safety_prediction"] = pred
        if measure:
            from controllers.registry import make_controller
            from testbed.runner import simulate

            row["measured_min_h_m"] = simulate(scenario, make_controller(name), 0).metrics[
                "min_h_m"]
        rows.append(row)
    result = {"omega": GRID.tolist(), "designs": rows, "paper_table_iii": PAPER_TABLE_III,
              "obstacle_arc_s": arc_s}
    (out / "robustness.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "robustness.md").write_text(_markdown(rows, arc_s))
    _plot(rows, out / "mu_bounds.png")
    return result


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}"


def _markdown(rows: list[dict[str, Any]], arc_s: float) -> str:
    lines = [
        "# Robustness of the synthesized designs (Table III, Fig. 8)",
        "",
        "Each design on the model it was certified on (`controllers/synthesized/NAME.plant.npz`);",
        "`common` columns: the design's tracking part on the classical-mu model (Delta_p plus",
        "tracking performance), the same model for all. mu_cbf has no row of its own: its linear",
        "part is `mu`, and the CBF-QP filter is nonlinear, outside what mu analysis covers.",
        "",
        "| design | norm T_zw (ours) | norm T_zw (paper) | mu upper | mu lower | mu (paper) "
        "| RS mu | robust stability | common mu | common RS mu |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = PAPER_TABLE_III.get(r["design"])
        lines.append(
            f"| {r['design']} | {_fmt(r['hinf_norm_Tzw'])} | {_fmt(paper[0]) if paper else '-'} "
            f"| {_fmt(r['mu_upper_peak'])} | {_fmt(r['mu_lower_peak'])} "
            f"| {_fmt(paper[1]) if paper else '-'} | {_fmt(r['rs_mu_peak'])} "
            f"| {_fmt(r['robust_stability'])} | {_fmt(r['common_mu_peak'])} "
            f"| {_fmt(r['common_rs_mu_peak'])} |"
        )
    lines += ["", "Paper, cascaded mu-CBF: norm 0.96, mu 0.74, robust stability yes.", ""]
    preds = [r for r in rows if "safety_prediction" in r]
    if preds:
        lines += [
            "## Safety margin: prediction against MuJoCo",
            "",
            "min h ~= alpha h_act - (1 - alpha) depth, depth = 3 cm; alpha at DC and at the",
            f"obstacle-arc frequency pi / {arc_s:.2f} s. Measured: `paper`, seed 0.",
            "",
            "| design | h_act [cm] | alpha DC | predicted min h DC [cm] | alpha arc "
            "| predicted min h arc [cm] | measured min h [cm] |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in preds:
            p = r["safety_prediction"]
            lines.append(
                f"| {r['design']} | {100 * p['activation_m']:.1f} | {p['alpha_dc']:.3f} "
                f"| {100 * p['predicted_min_h_dc_m']:.2f} | {p['alpha_arc']:.3f} "
                f"| {100 * p['predicted_min_h_arc_m']:.2f} "
                f"| {_fmt(100 * r['measured_min_h_m']) if 'measured_min_h_m' in r else '-'} |"
            )
    return "\n".join(lines) + "\n"


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        (line,) = ax.semilogx(GRID, r["mu_upper"], label=f"{r['design']} upper")
        ax.semilogx(GRID, r["mu_lower"], "--", color=line.get_color(), label=f"{r['design']} lower")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu [-]")
    ax.set_title("Structured singular value on each design's certified model")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    fig.savefig(path.with_suffix(".svg"))
    plt.close(fig)
