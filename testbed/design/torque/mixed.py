"""D-G-K on the torque-level arm: the mass error as six real parameters instead of a cover.

The torque law tau = M0(q) (qddot_d + T u) + c0 gives the arm the input (I + E) u,
I + E = T^-1 M(q)^-1 M0(q) T (docs/regimes.md, "Torque level"). M is affine in the link
parameters p = (m1, m2, m3, I1, I2, I3) (masses [kg], inertias about the joint axis
[kg m^2]): M = M_fixed + sum_j p_j A_j (:func:`mass_basis`). With p_j = p_j0 (1 + spread
delta_j) (:class:`~controllers.robust.structure.lft.UReal`), M = M0 + sum_j delta_j N_j, and in u
units T N_j T = P_j P_j^T (rank r_j: 1 for m1 and the inertias, 2 for m2, m3). The plant input is
the static LFT u_eff = u - (T M0 T)^-1 sum_j P_j w_j, z_j = P_j^T u_eff, w_j = delta_j z_j
(:class:`ParametricMass`), each delta_j a repeated real scalar of size r_j.

:func:`mixed_tracking`: :func:`torque_tracking` with that structure at q0 for Delta_p (the
cover W_I); :func:`design_pair` designs on it (docs/robust-synthesis.md).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Sequence

import control as ct
import numpy as np
import scipy.linalg as sla

from controllers.lti.inverse_dynamics import lti_controller
from controllers.lti.spec import LTISpec
from controllers.robust import dgk
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.structure.lft import UncertainSystem, UReal, lft_upper, pull_delta
from controllers.robust.synthesis.closed_loop import default_omega
from controllers.robust.synthesis.dgk import certified_mixed_mu
from testbed.arm.model import CONTROL_PERIOD_S, NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.plants import GeneralizedPlant, vec
from testbed.design.stored import Design
from testbed.design.torque.designs import design_record, synthesize_torque_design
from testbed.design.torque.plants import TorqueWeights, disturbance_bound, torque_tracking
from testbed.design.torque.synthesis import prepare_torque
from testbed.runner import simulate
from testbed.runner.plant import nominal_arm_model, scale_links
from testbed.scenarios import Scenario, Uncertainty

#: The six uncertain link parameters, in BLK order.
PARAMETERS: tuple[str, ...] = ("m1", "m2", "m3", "I1", "I2", "I3")
#: Index of the principal inertia about the joint axis z in ``body.inertia`` (MJCF diaginertia).
AXIS = 2
#: D-G-K iterations (the first is the D-K start), stride on the default grid (AB13MD with 8
#: real scalars: 0.05-9 s per frequency, the full LMI more).
DGK_ITER, GRID_STRIDE = 3, 3
#: Eigenvalues of T N_j T below this fraction of the largest are dropped (the rank r_j).
RANK_TOL = 1e-9


def scaled_arm(scenario: Scenario, mass_scale: Sequence[float] | Array,
               inertia_scale: Sequence[float] | Array) -> NominalArm:
    """The nominal arm with link masses and inertias scaled as ``make_plant`` scales them."""
    arm = NominalArm(nominal_arm_model(scenario))
    scale_links(arm.model, mass_scale, inertia_scale)
    return arm


def parameters(scenario: Scenario) -> tuple[UReal, ...]:
    """The six link parameters at +-``uncertainty.spread`` of their nominal values."""
    arm = NominalArm(nominal_arm_model(scenario))
    nominal = np.concatenate([arm.masses(), arm.inertias()[:, AXIS]])
    pct = 100.0 * scenario.uncertainty.spread
    return tuple(UReal(n, float(v), percent=pct) for n, v in zip(PARAMETERS, nominal, strict=True))


def mass_basis(scenario: Scenario, q: Array) -> tuple[Array, Array]:
    """(M_fixed (3, 3), A (6, 3, 3)): M(q) = M_fixed + sum_j p_j A_j [kg m^2].

    A_j = (M(2 p_j0) - M(p_j0)) / p_j0: parameter j doubled, exact because M is affine in it.
    """
    p0 = np.array([p.nominal for p in parameters(scenario)])
    m0 = NominalArm(nominal_arm_model(scenario)).mass_matrix(q)
    basis = np.zeros((6, 3, 3))
    for j in range(6):
        scale = np.where(np.arange(6) == j, 2.0, 1.0)
        basis[j] = (scaled_arm(scenario, scale[:3], scale[3:]).mass_matrix(q) - m0) / p0[j]
    return m0 - np.einsum("j,jkl->kl", p0, basis), basis


@dataclasses.dataclass(frozen=True)
class ParametricMass:
    """The static LFT of the plant input at q0: u_eff = F_u(lft.m, diag(delta_j I_rj)) u.

    Attributes
    ----------
    q, transform, m0 : (3,), (3, 3), (3, 3)
        q0 [rad], T = Mbar^-1/2 [kg^-1/2 m^-1], M0(q0) [kg m^2].
    basis, fixed, params : (6, 3, 3), (3, 3), tuple of UReal
        A_j(q0) [m^2 for masses, 1 for inertias], M_fixed(q0) [kg m^2], the parameters.
    factors : tuple of (3, r_j) arrays
        P_j with T N_j T = P_j P_j^T, N_j = scale_j A_j [u units, dimensionless].
    lft : UncertainSystem
        Inputs [w (sum r_j); u (3)], outputs [z; u_eff]; one real block per parameter.

    """

    q: Array
    transform: Array
    m0: Array
    fixed: Array
    basis: Array
    params: tuple[UReal, ...]
    factors: tuple[Array, ...]
    lft: UncertainSystem

    @property
    def ranks(self) -> tuple[int, ...]:
        """r_j per parameter."""
        return tuple(int(f.shape[1]) for f in self.factors)

    @property
    def blk(self) -> list[list[int]]:
        """BLK rows of the real structure: ``[-r_j, 0]`` per parameter."""
        return [[-r, 0] for r in self.ranks]

    def mass_matrix(self, delta: Array) -> Array:
        """M(q0) at normalized ``delta`` (6,), from the affine model [kg m^2]."""
        p = np.array([par.value(d) for par, d in zip(self.params, delta, strict=True)])
        return np.asarray(self.fixed + np.einsum("j,jkl->kl", p, self.basis))

    def exact(self, delta: Array) -> Array:
        """I + E = T^-1 M(q0, delta)^-1 M0(q0) T, the closed form."""
        t = self.transform
        return np.asarray(np.linalg.solve(t, np.linalg.solve(self.mass_matrix(delta),
                                                             self.m0 @ t)))

    def corner_error(self) -> float:
        """Max over the 64 corners of sigma_max(E), E = T^-1 M^-1 M0 T - I at q0."""
        return float(max(np.linalg.norm(self.exact(d) - np.eye(3), 2) for d in corners()))

    def sample(self, delta: Array) -> Array:
        """The same map through the LFT (:meth:`UncertainSystem.sample`)."""
        out = self.lft.sample(dict(zip(PARAMETERS, (float(d) for d in delta), strict=True)))
        return np.asarray(out.D)


def parametric_mass(scenario: Scenario, q: Array, transform: Array) -> ParametricMass:
    """:class:`ParametricMass` of ``scenario``'s arm at ``q`` with T = ``transform``."""
    t = np.asarray(transform, dtype=float)
    params = parameters(scenario)
    fixed, basis = mass_basis(scenario, q)
    m0 = fixed + np.einsum("j,jkl->kl", [p.nominal for p in params], basis)
    factors = []
    for par, a in zip(params, basis, strict=True):
        vals, vecs = np.linalg.eigh(t @ (par.scale * a) @ t)
        keep = vals > RANK_TOL * vals.max()
        factors.append(vecs[:, keep] * np.sqrt(vals[keep]))
    p_all = np.hstack(factors)
    d21, nr = -np.linalg.solve(t @ m0 @ t, p_all), p_all.shape[1]
    d = np.block([[p_all.T @ d21, p_all.T], [d21, np.eye(3)]])
    sys = ct.ss(np.zeros((0, 0)), np.zeros((0, nr + 3)), np.zeros((nr + 3, 0)), d,
                inputs=vec("wr", nr) + vec("u"), outputs=vec("zr", nr) + vec("ue"))
    ends = np.cumsum([f.shape[1] for f in factors])
    blocks = [(n, [-(e - b), 0], vec("zr", nr)[b:e], vec("wr", nr)[b:e])
              for n, b, e in zip(PARAMETERS, np.r_[0, ends[:-1]], ends, strict=True)]
    return ParametricMass(q=np.asarray(q, dtype=float), transform=t, m0=m0, fixed=fixed,
                          basis=basis, params=params, factors=tuple(factors),
                          lft=pull_delta(sys, blocks))


def corners(n: int = 6) -> Array:
    """The 2^n sign combinations (2^n, n) of n normalized parameters."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=n)))


def path_mass_error(scenario: Scenario, transform: Array, stride: int = 50
                    ) -> tuple[Array, Array]:
    """Path samples q (K, 3) [rad] every ``stride`` periods of a lap, and their corner errors.

    The second array (K,): :meth:`ParametricMass.corner_error` at each sample.
    """
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.path.period_s)
    qs = np.asarray(traj.q[::stride])
    return qs, np.array([parametric_mass(scenario, q, transform).corner_error() for q in qs])


def mixed_tracking(g: ct.StateSpace, pm: ParametricMass, w: TorqueWeights, d_gain: float,
                   feedback: float) -> GeneralizedPlant:
    """:func:`torque_tracking` with Delta_p replaced by ``pm``'s real parameters.

    Delta = diag(delta_m1 I_r1, ..., delta_I3 I_r6 (real), Delta_k (3x3 complex),
    Delta_perf [9, 6]). The cover's channel (wd into the plant input, zd = W_I u) is driven
    by the LFT: wd = D21 w_r, z_r = D12 u + D11 w_r (D22 = I: u_eff = u + wd, before the
    disturbance and Delta_k enter, as in :func:`torque_tracking`).
    """
    base = torque_tracking(g, ct.tf([0.0], [1.0]), w, d_gain, feedback)
    p, d = base.P, np.asarray(pm.lft.m.D)
    nr = sum(pm.ranks)
    d11, d12, d21 = d[:nr, :nr], d[:nr, nr:], d[nr:, :nr]
    rest = p.ninputs - 3  # P's inputs after wd: wk, r, d, nv, u
    right = sla.block_diag(d21, np.eye(rest))
    top = np.hstack([d11, np.zeros((nr, rest - 3)), d12])
    c = np.vstack([np.zeros((nr, p.nstates)), np.asarray(p.C)[3:]])
    dd = np.vstack([top, np.asarray(p.D)[3:] @ right])
    mixed = ct.ss(p.A, np.asarray(p.B) @ right, c, dd)
    return GeneralizedPlant(mixed, blk=pm.blk + base.blk[1:], nmeas=base.nmeas, ncon=base.ncon,
                            inputs=vec("wr", nr) + base.inputs[3:],
                            outputs=vec("zr", nr) + base.outputs[3:])


@dataclasses.dataclass(frozen=True)
class MixedDesigns:
    """The complex-cover ``mu`` and ``mu_dgk`` (D-G-K on :func:`mixed_tracking` at q0).

    ``mixed_mu``: certified mixed mu on ``plant.blk`` (``mu_dgk``'s grid); ``seconds`` [s]:
    ``mu`` (the cover design's D-K), ``dgk`` (D-G-K started from it).
    """

    plant: GeneralizedPlant
    mass: ParametricMass
    designs: dict[str, Design]
    mixed_mu: dict[str, float]
    seconds: dict[str, float]


def design_pair(scenario: Scenario, max_iter: int = DGK_ITER) -> MixedDesigns:
    """Both designs on ``scenario``'s arm, q0 the path's largest mass error.

    The mixed designs run on every :data:`GRID_STRIDE`-th point of the default grid.
    """
    ctx, transform, residual = prepare_torque(scenario)
    qs, sigma = path_mass_error(scenario, transform)
    pm = parametric_mass(scenario, qs[int(np.argmax(sigma))], transform)
    w = TorqueWeights()
    gp = mixed_tracking(ctx.plant, pm, w, disturbance_bound(scenario, transform), residual.bound)
    t0 = time.perf_counter()
    cover = synthesize_torque_design("mu", ctx, transform, residual, verbose=False)
    t1 = time.perf_counter()
    omega = np.asarray(default_omega(gp.P))[::GRID_STRIDE]
    res = dgk(gp.P, gp.nmeas, gp.ncon, gp.blk, omega=omega, start=cover.K, fit_order=2,
              max_iter=max_iter)  # the cover design is the first iterate
    t2 = time.perf_counter()
    k, w_mu = res.K, np.asarray(res.omega)
    mu = {n: certified_mixed_mu(gp.P.lft(c, nu=gp.ncon, ny=gp.nmeas),
                                BlockStructure.from_blk(gp.blk), w_mu)[0]
          for n, c in (("mu", cover.K), ("mu_dgk", k))}
    info = {"design": "mu_dgk", "method": "dgk (D-G-K) from the complex-cover mu",
            "blk": gp.blk, "mu_peak": mu["mu_dgk"], "gamma": res.gamma,
            "best_iteration": res.best_iteration, "q0": pm.q.tolist(), "seconds": t2 - t1}
    mixed = design_record("mu_dgk", ctx, gp, k, w_mu, transform, w, info)
    return MixedDesigns(plant=gp, mass=pm, designs={"mu": cover, "mu_dgk": mixed}, mixed_mu=mu,
                        seconds={"mu": t1 - t0, "dgk": t2 - t1})


def corner_gains(cl: ct.StateSpace, ranks: Sequence[int], radius: float, omega: Array
                 ) -> tuple[Array, Array]:
    """At each of the 64 corners ``radius * signs`` of the real parameters (Delta_k = 0).

    ``cl``: F_l(P, K) of :func:`mixed_tracking`. Returns (stable (64,), the peak over
    ``omega`` [rad/s] of sigma_max of the performance channels (64,)).
    """
    nr, nk, stable, gain = sum(ranks), 3, [], []
    for signs in corners(len(ranks)):
        delta = np.zeros((nr + nk, nr + nk))
        delta[:nr, :nr] = np.diag(np.repeat(radius * signs, ranks))
        perf = lft_upper(cl, delta)  # Delta_k = 0: the performance channels remain
        assert isinstance(perf, ct.StateSpace)
        stable.append(bool(np.all(np.linalg.eigvals(perf.A).real < 0)))
        gain.append(np.linalg.norm(freqresp_batch(perf, omega), 2, axis=(1, 2)).max())
    return np.array(stable), np.array(gain)


def corner_rmse(spec: LTISpec, scenario: Scenario, seed: int = 0) -> Array:
    """End-effector RMSE [m] at the 8 corners (a link's mass and inertia scaled alike)."""
    s, out = scenario.uncertainty.spread, []
    for a, b, c in itertools.product((1 - s, 1 + s), repeat=3):
        run = simulate(dataclasses.replace(scenario, uncertainty=Uncertainty(
            mode="fixed", mass_scale=(a, b, c), inertia_scale=(a, b, c))), lti_controller(spec),
            seed)
        out.append(np.nan if run.diverged else float(run.metrics["rmse_m"]))
    return np.array(out)
