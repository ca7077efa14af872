"""What each certificate covers: LTI mu and the time-varying bounds of every safety-aware design.

A mu upper bound with frequency-dependent D certifies a design against frozen (LTI) blocks only.
The safety activation is not frozen: theta(t) switches between 0 and 1 and the normal n turns
along the arc, so the real element 2 theta n n^T - I of ``Delta_Theta`` varies in time with norm
exactly 1; the Jacobian error ``Delta_J`` and the curvature residual ``delta_s`` vary with the
configuration; only the mass error behind ``Delta_p`` (and the torque level's frozen stiffness
``Delta_k``) is a constant parameter. For each design, from its stored ``NAME.plant.npz``
(N = F_l(P, K) rebuilt from P and K, checked against the stored N, on the stored grid):

- ``lti_mu``, ``lti_rs``: mu upper bounds (``mussv``) over every block and over the uncertainty
  blocks alone (frequency-dependent D everywhere: LTI blocks only);
- ``tv_rs``: the scaled small-gain bound over the uncertainty blocks with constant D on the
  time-varying blocks and frequency-dependent D on the parametric ones
  (:func:`controllers.robust.mu.constant.constant_d_bound`): below 1, robust stability against
  every time-varying activation, normal and Jacobian error within their bounds;
- ``tv_rp``: the same over every block, the performance block constant too: below 1, the
  performance as an induced L2 gain under the same time variation;
- ``every_rs``, ``every_rp``: constant D on every block (``Delta_p`` time-varying too, as the
  linearization's drift along the path would be), confirmed between grid points by ``ab13dd``.

docs/formulation.md, "What each certificate covers", tabulates them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from controllers.registry import SYNTHESIZED_DIR
from controllers.robust.mu.constant import ConstantDBound, constant_d_bound
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.lft import lft_lower
from testbed.design.stored import load_analysis
from testbed.errors import TestbedError

#: Relative gap allowed between F_l(P, K) rebuilt and the stored N.
LFT_RTOL = 1e-6


@dataclass(frozen=True)
class BlockRoles:
    """What each BLK row of a design stands for, and which rows vary in time."""

    names: tuple[str, ...]
    time_varying: tuple[int, ...]


_VELOCITY_TASK = BlockRoles(("Delta_p", "Delta_Theta", "Delta_J", "perf"), (1, 2))
_TORQUE = BlockRoles(("Delta_p", "Delta_k", "delta_theta", "delta_s", "perf"), (2, 3))
#: The safety-aware stored designs (``REGIME/NAME`` under controllers/synthesized/).
ROLES: dict[str, BlockRoles] = {
    "dsa_mu": BlockRoles(("Delta_p", "delta_theta", "delta_s", "perf"), (1, 2)),
    "dsa_mu_literal": BlockRoles(("Delta_p", "delta_s", "perf"), (1,)),
    "dsa_mu_task": _VELOCITY_TASK,
    "dsa_mu_tv": _VELOCITY_TASK,
    "paper_torque/dsa_mu": _TORQUE,
    "paper_torque/dsa_mu_task": _TORQUE,
}


@dataclass(frozen=True)
class Certificate:
    """The bounds of one design (module docstring); frequencies [rad/s]."""

    design: str
    roles: BlockRoles
    lti_mu: float
    lti_rs: float
    tv_rs: float
    tv_rp: float
    every_rs: float | None
    every_rp: float | None
    tv_rs_omega: float | None
    tv_rp_omega: float | None

    @property
    def verdict_rs(self) -> str:
        """What ``tv_rs`` supports about robust stability."""
        return _verdict("robust stability", self.tv_rs)

    @property
    def verdict_rp(self) -> str:
        """What ``tv_rp`` supports about robust performance."""
        return _verdict("robust performance", self.tv_rp)


def _verdict(what: str, bound: float) -> str:
    if bound < 1.0:
        return f"{what}: certified below 1 against time-varying activation ({bound:.3f})"
    return f"{what}: not certified against time-varying activation ({bound:.3f} >= 1)"


def _closed_loop(name: str, directory: Path) -> tuple[ct.StateSpace, list[list[int]], np.ndarray]:
    """N = F_l(P, K) of a stored design, its BLK rows and its grid [rad/s]."""
    regime, _, short = name.rpartition("/")
    stored = load_analysis(directory / regime if regime else directory, short)
    omega = np.asarray(stored["omega"], dtype=float)
    n = lft_lower(stored["P"], stored["K"])
    assert isinstance(n, ct.StateSpace)
    resp, kept = freqresp_batch(n, omega), freqresp_batch(stored["N"], omega)
    gap = float(np.max(np.abs(resp - kept)) / np.max(np.abs(kept)))
    if gap > LFT_RTOL:
        raise TestbedError(f"{name}: F_l(P, K) differs from the stored N by {gap:.2e}")
    return n, stored["blk"], omega


def time_varying_bounds(n: ct.StateSpace, blk: list[list[int]], omega: np.ndarray,
                        time_varying: tuple[int, ...],
                        every_constant: bool = True) -> dict[str, float | None]:
    """The bounds of the module docstring for one closed loop N on ``omega`` [rad/s].

    ``time_varying`` are the BLK rows of the time-varying blocks; ``every_constant`` also
    computes the bounds with constant D on every block (slower). Keys: ``lti_mu``, ``lti_rs``,
    ``tv_rs``, ``tv_rp``, ``every_rs``, ``every_rp`` (None without ``every_constant``), and the
    peak frequencies ``tv_rs_omega``, ``tv_rp_omega`` [rad/s].
    """
    n_w = sum(abs(r[0]) if r[1] == 0 else r[0] for r in blk[:-1])
    n_z = sum(abs(r[0]) if r[1] == 0 else r[1] for r in blk[:-1])
    robust = n[:n_z, :n_w]
    mu = mussv(n, blk, omega, lower=False)
    mu_rs = mussv(robust, blk[:-1], omega, lower=False)
    rs = constant_d_bound(robust, blk[:-1], omega, constant=time_varying, mu=mu_rs)
    rp = constant_d_bound(n, blk, omega, constant=time_varying + (len(blk) - 1,), mu=mu)
    every: tuple[ConstantDBound, ConstantDBound] | None = None
    if every_constant:
        every = (constant_d_bound(robust, blk[:-1], omega, mu=mu_rs),
                 constant_d_bound(n, blk, omega, mu=mu))
    return {"lti_mu": float(mu.peak), "lti_rs": float(mu_rs.peak), "tv_rs": rs.bound,
            "tv_rp": rp.bound, "every_rs": None if every is None else every[0].bound,
            "every_rp": None if every is None else every[1].bound,
            "tv_rs_omega": rs.peak_omega, "tv_rp_omega": rp.peak_omega}


def certificate(name: str, directory: Path = SYNTHESIZED_DIR,
                every_constant: bool = True) -> Certificate:
    """The LTI and time-varying bounds of the stored design ``name`` (``REGIME/NAME`` too).

    ``every_constant`` also computes the bounds with constant D on every block (slower).
    """
    if name not in ROLES:
        raise TestbedError(f"no block roles for {name!r}; known: {', '.join(ROLES)}")
    roles = ROLES[name]
    n, blk, omega = _closed_loop(name, Path(directory))
    if len(blk) != len(roles.names):
        raise TestbedError(f"{name}: BLK {blk} has {len(blk)} rows, roles name "
                           f"{len(roles.names)}")
    bounds = time_varying_bounds(n, blk, omega, roles.time_varying, every_constant)
    return Certificate(design=name, roles=roles, **bounds)  # type: ignore[arg-type]


def certificates(names: tuple[str, ...] | None = None, directory: Path = SYNTHESIZED_DIR,
                 every_constant: bool = True) -> list[Certificate]:
    """:func:`certificate` of every safety-aware design stored under ``directory``."""
    root = Path(directory)
    found = tuple(n for n in ROLES if (root / f"{n}.plant.npz").is_file())
    return [certificate(n, root, every_constant) for n in (names or found)]


def as_dict(c: Certificate) -> dict[str, object]:
    """Plain data of a certificate (its roles as block names and the time-varying rows)."""
    data = {k: v for k, v in vars(c).items() if k != "roles"}
    return {**data, "blocks": list(c.roles.names), "time_varying": list(c.roles.time_varying),
            "verdict_rs": c.verdict_rs, "verdict_rp": c.verdict_rp}


def from_dict(data: dict[str, object]) -> Certificate:
    """:func:`as_dict` read back."""
    fields = {k: v for k, v in data.items()
              if k not in ("blocks", "time_varying", "verdict_rs", "verdict_rp")}
    roles = BlockRoles(tuple(data["blocks"]), tuple(data["time_varying"]))  # type: ignore[arg-type]
    return Certificate(roles=roles, **fields)  # type: ignore[arg-type]


def markdown_table(certs: list[Certificate]) -> str:
    """The table of docs/formulation.md, "What each certificate covers"."""
    head = ("| design | blocks (time-varying in bold) | LTI mu (RS) | TV RS | TV RP "
            "| every D constant: RS / RP | verdict |\n|---|---|---|---|---|---|---|")
    rows = [head]
    for c in certs:
        blocks = ", ".join(f"**{b}**" if i in c.roles.time_varying else b
                           for i, b in enumerate(c.roles.names[:-1]))
        every = ("-" if c.every_rs is None or c.every_rp is None
                 else f"{c.every_rs:.4f} / {c.every_rp:.4f}")
        verdict = ("RS and RP certified" if c.tv_rp < 1 else "RS certified, RP not"
                   if c.tv_rs < 1 else "neither certified")
        rows.append(f"| `{c.design}` | {blocks} | {c.lti_mu:.4f} ({c.lti_rs:.4f}) | "
                    f"{c.tv_rs:.4f} | {c.tv_rp:.4f} | {every} | {verdict} |")
    return "\n".join(rows)
