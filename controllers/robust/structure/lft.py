"""Linear fractional transformations and uncertain models.

Conventions (positive feedback, as in Zhou, Doyle & Glover):

* ``lft_upper(P, Delta) = F_u(P, Delta) = P22 + P21 Delta (I - P11 Delta)^{-1} P12``: Delta
  closes P's FIRST outputs onto its FIRST inputs;
* ``lft_lower(P, K) = F_l(P, K) = P11 + P12 K (I - P22 K)^{-1} P21``: K closes P's LAST
  outputs onto its LAST inputs.

The partition sizes follow from the shape of Delta (or K): a ``q``-by-``p`` Delta takes ``p``
outputs and feeds ``q`` inputs. Both work on ``control.StateSpace`` and constant matrices, and
raise :class:`~controllers.robust.errors.RobustControlError` when the loop is ill-posed
(``I - P11 Delta(inf)`` singular).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.robust._types import ComplexArray, FloatArray, IntArray
from controllers.robust.errors import RobustControlError
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["UReal", "UncertainSystem", "lft_lower", "lft_upper", "pull_delta"]

_WELL_POSED_RCOND = 1e-12  # smallest reciprocal condition of I - D11 D_Delta accepted

System: TypeAlias = control.StateSpace | FloatArray | ComplexArray


def _as_ss(x: System | ArrayLike) -> tuple[control.StateSpace, bool]:
    if isinstance(x, control.StateSpace):
        return x, False
    if isinstance(x, control.LTI):
        raise RobustControlError("convert transfer functions with control.ss() first")
    arr = np.atleast_2d(np.asarray(x))
    if arr.ndim != 2:
        raise RobustControlError(f"a constant LFT operand must be a matrix, got {arr.shape}")
    return control.ss(np.zeros((0, 0)), np.zeros((0, arr.shape[1])),
                      np.zeros((arr.shape[0], 0)), arr), True


def _close(a: NDArray, b: NDArray, c: NDArray, d: NDArray, uc: IntArray,
           yc: IntArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Close ``u[uc] = y[yc]`` on a state-space quadruple; the rest stay external."""
    ue = np.setdiff1d(np.arange(b.shape[1]), uc)
    ye = np.setdiff1d(np.arange(c.shape[0]), yc)
    dcc = d[np.ix_(yc, uc)]
    lhs = np.eye(uc.size) - dcc
    if uc.size and (not np.all(np.isfinite(lhs)) or 1.0 / np.linalg.cond(lhs) < _WELL_POSED_RCOND):
        raise RobustControlError(
            "ill-posed interconnection: I - D11 D_Delta (feedthrough around the closed loop) "
            "is singular"
        )
    r = np.linalg.inv(lhs) if uc.size else np.zeros((0, 0))
    bc, be = b[:, uc], b[:, ue]
    cc, ce = c[yc, :], c[ye, :]
    dce, dec, dee = d[np.ix_(yc, ue)], d[np.ix_(ye, uc)], d[np.ix_(ye, ue)]
    return (a + bc @ r @ cc, be + bc @ r @ dce, ce + dec @ r @ cc, dee + dec @ r @ dce)


def _lft(p: System, k: System | ArrayLike, upper: bool) -> System:
    pss, p_const = _as_ss(p)
    kss, k_const = _as_ss(k)
    ny_k, nu_k = kss.noutputs, kss.ninputs  # K: nu_k inputs (from P), ny_k outputs (to P)
    if nu_k > pss.noutputs or ny_k > pss.ninputs:
        raise RobustControlError(
            f"{'Delta' if upper else 'K'} is {ny_k}x{nu_k} but P has only {pss.noutputs} outputs "
            f"and {pss.ninputs} inputs"
        )
    dt = control.common_timebase(pss.dt, kss.dt) if not (p_const or k_const) else (
        kss.dt if p_const else pss.dt)
    n_p, n_k = pss.nstates, kss.nstates
    a = np.block([[pss.A, np.zeros((n_p, n_k))], [np.zeros((n_k, n_p)), kss.A]])
    b = np.block([[pss.B, np.zeros((n_p, nu_k))], [np.zeros((n_k, pss.ninputs)), kss.B]])
    c = np.block([[pss.C, np.zeros((pss.noutputs, n_k))], [np.zeros((ny_k, n_p)), kss.C]])
    d = np.block([[pss.D, np.zeros((pss.noutputs, nu_k))],
                  [np.zeros((ny_k, pss.ninputs)), kss.D]])
    mp, pp = pss.ninputs, pss.noutputs
    p_in = np.arange(ny_k) if upper else np.arange(mp - ny_k, mp)
    p_out = np.arange(nu_k) if upper else np.arange(pp - nu_k, pp)
    # close P's inputs on K's outputs, and K's inputs on P's outputs
    uc = np.concatenate([p_in, mp + np.arange(nu_k)])
    yc = np.concatenate([pp + np.arange(ny_k), p_out])
    a2, b2, c2, d2 = _close(a, b, c, d, uc, yc)
    if p_const and k_const:
        return d2
    return control.ss(a2, b2, c2, d2, dt)


def lft_upper(p: System, delta: System | ArrayLike) -> System:
    """Upper LFT ``F_u(P, Delta) = P22 + P21 Delta (I - P11 Delta)^{-1} P12``.

    Parameters
    ----------
    p : control.StateSpace or ndarray
        The interconnection; its first ``Delta.ninputs`` outputs feed Delta and its first
        ``Delta.noutputs`` inputs come from Delta.
    delta : control.StateSpace or array_like
        A ``q``-by-``p`` (constant or dynamic) Delta.

    Returns
    -------
    control.StateSpace, or ndarray when both operands are constant.

    """
    return _lft(p, delta, upper=True)


def lft_lower(p: System, k: System | ArrayLike) -> System:
    """Lower LFT ``F_l(P, K) = P11 + P12 K (I - P22 K)^{-1} P21`` (positive feedback).

    ``K`` takes P's last ``K.ninputs`` outputs (measurements) and drives P's last
    ``K.noutputs`` inputs (controls). Returns an ndarray when both operands are constant.
    """
    return _lft(p, k, upper=False)


@dataclass(frozen=True)
class UReal:
    """An uncertain real parameter, like MATLAB's ``ureal``: ``p = center + scale * delta``.

    Give either ``range=(lo, hi)`` (then ``center = (lo + hi) / 2``, ``scale = (hi - lo) / 2``)
    or ``percent`` (``center = nominal``, ``scale = |nominal| percent / 100``). For an
    asymmetric range ``delta = 0`` is the range's centre, not the nominal; use
    :meth:`normalize` to get the delta of any value.
    """

    name: str
    nominal: float
    range: tuple[float, float] | None = None
    percent: float | None = None
    center: float = field(init=False)
    scale: float = field(init=False)

    def __post_init__(self) -> None:
        if (self.range is None) == (self.percent is None):
            raise RobustControlError(f"ureal {self.name!r}: give exactly one of range or percent")
        if self.range is not None:
            lo, hi = (float(v) for v in self.range)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise RobustControlError(f"ureal {self.name!r}: need lo < hi, got {self.range}")
            if not lo <= self.nominal <= hi:
                raise RobustControlError(
                    f"ureal {self.name!r}: nominal {self.nominal} outside range {self.range}"
                )
            center, scale = (lo + hi) / 2, (hi - lo) / 2
        else:
            pct = float(self.percent)  # type: ignore[arg-type]
            if not (np.isfinite(pct) and pct > 0) or self.nominal == 0:
                raise RobustControlError(
                    f"ureal {self.name!r}: percent must be > 0 with a nonzero nominal, got "
                    f"{self.percent} and {self.nominal}"
                )
            center, scale = float(self.nominal), abs(self.nominal) * pct / 100
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "scale", scale)

    @property
    def lft(self) -> FloatArray:
        """The 2x2 constant matrix ``M`` with ``lft_upper(M, [[delta]]) = center + scale*delta``."""
        return np.array([[0.0, 1.0], [self.scale, self.center]])

    def value(self, delta: float) -> float:
        """The parameter at normalized ``delta`` (|delta| <= 1 spans the range)."""
        return self.center + self.scale * float(delta)

    def normalize(self, value: float) -> float:
        """The normalized delta at which the parameter equals ``value``."""
        return (float(value) - self.center) / self.scale


@dataclass(frozen=True)
class UncertainSystem:
    """An augmented plant ``M`` with its uncertainty pulled out: ``G = F_u(M, Delta)``.

    Attributes
    ----------
    m : control.StateSpace
        Its first ``sum c_i`` outputs feed Delta, its first ``sum r_i`` inputs come from it.
    names : tuple of str
        One name per block, in BLK order.
    blk : BlockStructure
        The structure of Delta.

    """

    m: control.StateSpace
    names: tuple[str, ...]
    blk: BlockStructure

    def __post_init__(self) -> None:
        if len(self.names) != self.blk.nblocks or len(set(self.names)) != len(self.names):
            raise RobustControlError(
                f"need {self.blk.nblocks} distinct block names, got {self.names}"
            )
        rows, cols = self.blk.delta_shape
        if self.m.ninputs < rows or self.m.noutputs < cols:
            raise RobustControlError(
                f"M ({self.m.noutputs}x{self.m.ninputs}) too small for Delta {rows}x{cols}"
            )

    def nominal(self) -> control.StateSpace:
        """The system at ``Delta = 0``."""
        return self.sample({})

    def sample(self, values: Mapping[str, float | ArrayLike]) -> control.StateSpace:
        """The system at given normalized block values (missing names are 0).

        Scalars may be given as numbers; full blocks as ``r``-by-``c`` arrays.
        """
        unknown = set(values) - set(self.names)
        if unknown:
            raise RobustControlError(f"unknown blocks {sorted(unknown)}; valid: {self.names}")
        parts = [np.asarray(values.get(n, 0.0), dtype=complex) for n in self.names]
        for b, name, p in zip(self.blk.blocks, self.names, parts, strict=True):
            if b.kind == "real" and np.any(np.imag(p) != 0):
                raise RobustControlError(f"block {name!r} is real, got {p}")
            if b.kind == "full" and p.ndim == 0 and p != 0:
                raise RobustControlError(f"block {name!r} is full: give a {b.rows}x{b.cols} array")
        delta = self.blk.delta_from_blocks(
            [np.zeros((b.rows, b.cols), dtype=complex)
             if p.ndim == 0 and b.kind == "full" else p
             for b, p in zip(self.blk.blocks, parts, strict=True)]
        )
        out = lft_upper(self.m, delta.real if np.all(np.isreal(delta)) else delta)
        assert isinstance(out, control.StateSpace)
        return out


def pull_delta(
    sys: control.StateSpace,
    blocks: Sequence[tuple[str, Sequence[int], Sequence[str], Sequence[str]]],
) -> UncertainSystem:
    """Pull the uncertainty out of a system whose uncertain channels are named.

    Parameters
    ----------
    sys : control.StateSpace
        A system with ``input_labels``/``output_labels`` (python-control signal names).
    blocks : sequence of (name, blk_row, outputs_to_delta, inputs_from_delta)
        For each block: its name, its BLK row, the labels of the outputs that feed it and of
        the inputs it drives (``len(outputs) == c_i``, ``len(inputs) == r_i``).

    Returns
    -------
    UncertainSystem
        With the channels reordered: the uncertain ones first, in block order.

    """
    structure = BlockStructure.from_blk([row for _, row, _, _ in blocks])
    outs: list[str] = []
    ins: list[str] = []
    for (name, _, y, u), b in zip(blocks, structure.blocks, strict=True):
        if len(y) != b.cols or len(u) != b.rows:
            raise RobustControlError(
                f"block {name!r} ({b.rows}x{b.cols}) needs {b.cols} outputs and {b.rows} inputs, "
                f"got {list(y)} and {list(u)}"
            )
        outs += list(y)
        ins += list(u)
    for labels, have, kind in ((outs, sys.output_labels, "output"), (ins, sys.input_labels,
                                                                      "input")):
        missing = [x for x in labels if x not in have]
        if missing or len(set(labels)) != len(labels):
            raise RobustControlError(f"{kind} labels {missing or labels} not usable; valid: {have}")
    oi = [sys.output_labels.index(x) for x in outs]
    ii = [sys.input_labels.index(x) for x in ins]
    oi += [k for k in range(sys.noutputs) if k not in oi]
    ii += [k for k in range(sys.ninputs) if k not in ii]
    m = control.ss(sys.A, sys.B[:, ii], sys.C[oi, :], sys.D[np.ix_(oi, ii)], sys.dt,
                   inputs=[sys.input_labels[k] for k in ii],
                   outputs=[sys.output_labels[k] for k in oi])
    return UncertainSystem(m, tuple(name for name, _, _, _ in blocks), structure)
