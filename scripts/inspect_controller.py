"""Inspect a stored synthesized controller and recompute its mu certificate from scratch.

What it shows
-------------
What a synthesized controller file holds and how its robustness claim can be checked without
trusting the synthesis. A design is stored as three files in ``controllers/synthesized/``:
``NAME.npz`` + ``NAME.json``, the discrete (1 ms) controller the testbed runs and its sidecar
(:func:`controllers.lti.spec.load_lti`), and ``NAME.plant.npz``, the model it was certified on: the
continuous generalized plant P, the continuous controller K, the closed loop N, the frequency
grid and the block structure of Delta (:func:`testbed.design.velocity.designs.load_analysis`).

The script prints the controller (order, dt, inputs, spectral radius of A) and the synthesis
metadata of the sidecar (method, gamma, the recorded mu peak, the D-K history), then:

1. checks that the stored discrete controller is the Tustin image of the certified K: with
   s = (2 / dt) (z - 1) / (z + 1), K_d(e^{j w dt}) = K(j (2 / dt) tan(w dt / 2)) exactly;
2. closes the loop afresh, N = F_l(P, K) (:func:`controllers.robust.structure.lft.lft_lower`),
checks it
   against the stored N, and computes upper and lower bounds of mu on the stored grid with
   :func:`controllers.robust.mussv`, as ``tests/design/test_designs.py`` and
   :func:`testbed.design.analysis.design_robustness` do;
3. prints the fresh peak beside the recorded one. A peak < 1 certifies robust stability and
   performance for every Delta of the design's structure with ||Delta||_inf < 1 (the +-20 %
   plant family and the performance weights; for ``hinf``, whose model has only the
   performance block, nominal performance); >= 1 certifies nothing.

``--table-iii`` adds the design's row of Table III (:func:`design_robustness`: ||T_zw||_inf and
mu on the 400-point analysis grid, robust stability alone), a few seconds more.

How to run
----------
::

    python scripts/inspect_controller.py                  # dsa_mu
    python scripts/inspect_controller.py mu --plot
    python scripts/inspect_controller.py dsa_mu_literal   # the paper's SAGP: mu > 1

About 2 s for ``dsa_mu`` (order 47, a 64-state closed loop on 140 frequencies).

What it writes
--------------
Under ``--out`` (default ``out/inspect_controller``):

* ``NAME_mu.json`` -- controller facts, the recorded and recomputed peaks, the Tustin and LFT
  mismatches, and the bounds over frequency (``omega`` [rad/s], ``mu_upper``, ``mu_lower``);
* ``NAME_mu.png`` -- with ``--plot``: the bounds against frequency, with the mu = 1 line.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from controllers.lti.spec import LTISpec, load_lti
from controllers.registry import SYNTHESIZED_DIR
from controllers.robust import freqresp_batch, mussv
from controllers.robust.structure.lft import lft_lower
from testbed.design.stored import load_analysis

#: Frequencies of the Tustin check [rad/s], below the 1 kHz Nyquist frequency (3142 rad/s).
TUSTIN_CHECK_W = np.array([0.1, 1.0, 10.0, 100.0, 1000.0])


def tustin_mismatch(spec: LTISpec, k_cont: ct.StateSpace) -> float:
    """Max relative gap between K_d(e^{j w dt}) and K(j (2 / dt) tan(w dt / 2)) over w."""
    k_disc = ct.ss(spec.A, spec.B, spec.C, spec.D, spec.dt)
    gaps = []
    for w in TUSTIN_CHECK_W:
        kd = k_disc(np.exp(1j * w * spec.dt))
        kc = k_cont(1j * (2 / spec.dt) * np.tan(w * spec.dt / 2))
        gaps.append(np.max(np.abs(kd - kc)) / np.max(np.abs(kc)))
    return float(max(gaps))


def recompute_mu(directory: Path, name: str) -> dict[str, Any]:
    """Bounds on mu of a fresh N = F_l(P, K) on the stored grid, and its gap to the stored N."""
    stored = load_analysis(directory, name)
    omega = np.asarray(stored["omega"], dtype=float)
    fresh = lft_lower(stored["P"], stored["K"])
    assert isinstance(fresh, ct.StateSpace)  # P and K are systems, so is F_l(P, K)
    resp_fresh = freqresp_batch(fresh, omega)
    resp_stored = freqresp_batch(stored["N"], omega)
    lft_gap = float(np.max(np.abs(resp_fresh - resp_stored)) / np.max(np.abs(resp_stored)))
    bounds = mussv(resp_fresh, stored["blk"], omega=omega)
    return {
        "blk": stored["blk"], "closed_loop_states": int(fresh.nstates),
        "lft_mismatch": lft_gap, "K": stored["K"], "omega": omega,
        "mu_upper": np.asarray(bounds.upper, dtype=float),
        "mu_lower": np.asarray(bounds.lower, dtype=float),
        "mu_upper_peak": float(bounds.peak), "mu_lower_peak": float(bounds.peak_lower),
        "mu_peak_omega": float(bounds.peak_omega) if bounds.peak_omega is not None else None,
    }


def verdict(certified: bool, n_blocks: int) -> str:
    """What the peak certifies, for a Delta of ``n_blocks`` BLK rows (the last: performance)."""
    if not certified:
        return "mu >= 1: nothing is certified on the design's Delta"
    if n_blocks > 1:
        return "mu < 1: robust stability and robust performance on the design's Delta"
    return ("mu < 1 = ||N||_inf < 1 on the grid: nominal performance only (the design model "
            "has no uncertainty block)")


def describe(spec: LTISpec) -> None:
    """Print the controller and its synthesis metadata."""
    meta = spec.metadata.get("synthesis", {})
    print(f"controller {spec.name}: {spec.command_level} commands, order {spec.order}, "
          f"dt = {spec.dt:g} s, spectral radius of A = {spec.spectral_radius:.9f}")
    print(f"  inputs: {', '.join(spec.inputs)} ({spec.B.shape[1]} signals)"
          + (f", parameters {spec.input_params}" if spec.input_params else "")
          + (f"; feedforward {spec.feedforward}" if spec.feedforward else ""))
    print(f"  synthesis: {meta.get('method', '?')}; {meta.get('discretization', '?')}; "
          f"continuous order {meta.get('continuous_order', '?')}")
    print(f"  Delta blocks (BLK rows): {meta.get('blk')}")
    for key in ("gamma", "mu_peak", "mu_lower_peak", "best_iteration"):
        if key in meta:
            print(f"  {key:16s} {meta[key]}")
    for it in meta.get("history", []):
        print(f"    D-K iteration {it.get('iteration')}: gamma {it.get('gamma'):.6g}, "
              f"mu upper {it.get('mu_upper'):.6g}")


def plot(name: str, mu: dict[str, Any], recorded: float | None, path: Path) -> None:
    """Upper and lower mu bounds against frequency, with the mu = 1 line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogx(mu["omega"], mu["mu_upper"], label="upper bound")
    ax.semilogx(mu["omega"], mu["mu_lower"], "--", label="lower bound")
    ax.axhline(1.0, color="k", lw=0.8, label="mu = 1")
    if recorded is not None:
        ax.axhline(recorded, color="g", lw=0.8, ls=":", label=f"recorded peak {recorded:.4f}")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu [-]")
    ax.set_title(f"{name}: mu of F_l(P, K) on its certified model")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("name", nargs="?", default="dsa_mu",
                        help="stored design: hinf, mu, dsa_mu, dsa_mu_literal (default dsa_mu)")
    parser.add_argument("--directory", type=Path, default=SYNTHESIZED_DIR,
                        help="where NAME.npz, NAME.json, NAME.plant.npz are")
    parser.add_argument("--plot", action="store_true", help="write NAME_mu.png")
    parser.add_argument("--table-iii", action="store_true",
                        help="also print the design's Table III row (design_robustness)")
    parser.add_argument("--out", type=Path, default=Path("out/inspect_controller"),
                        help="output directory (default out/inspect_controller)")
    args = parser.parse_args(argv)

    spec = load_lti(args.directory / f"{args.name}.npz")
    describe(spec)
    recorded = spec.metadata.get("synthesis", {}).get("mu_peak")
    mu = recompute_mu(args.directory, args.name)
    tustin = tustin_mismatch(spec, mu["K"])
    print(f"stored controller vs Tustin image of the certified K: max relative gap {tustin:.2e}")
    print(f"fresh N = F_l(P, K) ({mu['closed_loop_states']} states) vs stored N: max relative "
          f"gap {mu['lft_mismatch']:.2e} on {len(mu['omega'])} frequencies")
    rel = abs(mu["mu_upper_peak"] - recorded) / recorded if recorded else None
    print(f"mu upper peak: recomputed {mu['mu_upper_peak']:.10f} at "
          f"{mu['mu_peak_omega']:.4g} rad/s, recorded {recorded}"
          + (f" (relative difference {rel:.1e})" if rel is not None else ""))
    print(f"mu lower peak: recomputed {mu['mu_lower_peak']:.10f}")
    certified = mu["mu_upper_peak"] < 1.0
    print(f"verdict: {verdict(certified, len(mu['blk']))}")

    if args.table_iii:
        from testbed.design.analysis import design_robustness

        row = design_robustness(args.name, args.directory)
        print("Table III row (400-point analysis grid): " + ", ".join(
            f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}"
            for k, v in row.items() if not isinstance(v, list)))

    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "name": spec.name, "order": spec.order, "dt": spec.dt, "inputs": list(spec.inputs),
        "spectral_radius": spec.spectral_radius, "blk": mu["blk"],
        "recorded_mu_peak": recorded, "recorded_gamma": spec.metadata["synthesis"].get("gamma"),
        "mu_upper_peak": mu["mu_upper_peak"], "mu_lower_peak": mu["mu_lower_peak"],
        "mu_peak_omega": mu["mu_peak_omega"], "certified": certified,
        "tustin_mismatch": tustin, "lft_mismatch": mu["lft_mismatch"],
        "omega": mu["omega"].tolist(), "mu_upper": mu["mu_upper"].tolist(),
        "mu_lower": mu["mu_lower"].tolist(),
    }
    written = [args.out / f"{args.name}_mu.json"]
    written[0].write_text(json.dumps(report, indent=2) + "\n")
    if args.plot:
        written.append(args.out / f"{args.name}_mu.png")
        plot(args.name, mu, recorded, written[-1])
    print("written: " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
