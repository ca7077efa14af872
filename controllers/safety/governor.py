"""``mu_proj``: a reference governor, the belief-aware limit made into a controller.

At reset the governor projects the end-effector reference onto the believed safe set
{h_believed >= m} (:func:`testbed.arm.projection.project_reference`: radially out of the
believed disc of radius R_o + d_s + m) and hands its inner controller a context whose
reference is the projected one; every step, the observation carries the projected reference
row. The inner controller of ``mu_proj`` is the synthesized ``mu`` behind a CBF filter at
d_m = 0: the backstop that keeps h_believed >= 0 when tracking lags the projected reference.

The ideal tracker of the projected reference is the physical floor of the comparison
(``docs/formulation.md``, "The belief-aware limit"); ``mu_proj`` shows how close a robust
tracker gets to it. The knob is the projection margin m [m]. The governor reports its inner
controller's diagnostics (:mod:`controllers.base`; ``mu_proj``: the backstop filter binding).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from controllers.base import Controller, ControllerContext, Observation
from controllers.batched import BatchPolicy, LoopedPolicy, batched_policy, copies
from testbed.arm.projection import project_reference
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.errors import ControllerError

#: Projection margin m [m]: the smallest margin with no violation of the ideal tracker over
#: the `paper` scenario's 1000 campaign belief draws (docs/formulation.md).
DEFAULT_PROJECTION_MARGIN = 0.0175


class ReferenceGovernor(Controller):
    """The inner controller tracking the reference projected onto {h_believed >= margin}.

    Parameters
    ----------
    inner : Controller
        The tracker (reset with the projected reference).
    margin : float
        Projection margin m >= 0 [m].
    name : str
        Controller name.

    """

    def __init__(self, inner: Controller, margin: float = DEFAULT_PROJECTION_MARGIN,
                 name: str = "mu_proj") -> None:
        if not (isinstance(margin, int | float) and math.isfinite(margin) and margin >= 0):
            raise ControllerError(f"projection margin must be a finite number >= 0 [m], got "
                                  f"{margin!r}")
        self.inner, self.margin, self.name = inner, float(margin), name
        self.command_level = inner.command_level
        self.diagnostics, self.safety_kind = inner.diagnostics, inner.safety_kind
        self._traj: JointTrajectory | None = None

    @property
    def reference(self) -> JointTrajectory | None:
        """The projected reference of the current run (set by :meth:`reset`)."""
        return self._traj

    def reset(self, context: ControllerContext) -> None:
        """Project this run's reference at the believed obstacle; reset the inner tracker."""
        bar = context.barrier
        self._traj = project_reference(context.reference, np.asarray(bar.centre, dtype=float),
                                       bar.ring_radius, self.margin, context.dt)
        self.inner.reset(dataclasses.replace(context, reference=self._traj))

    def step(self, obs: Observation) -> Array:
        """The inner controller's command for the projected reference row."""
        traj = self._traj
        if traj is None:
            raise ControllerError(f"{self.name}: step called before reset")
        k = obs.k
        return self.inner.step(obs._replace(q_d=traj.q[k], qdot_d=traj.qdot[k],
                                            qddot_d=traj.qddot[k]))

    def diagnose(self, out: Array) -> None:
        """The inner controller's flags of the last step."""
        self.inner.diagnose(out)

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """N governors in lockstep: the inner controller's batched policy.

        One projected reference per run; looped copies when the inner controller has no
        batched form.
        """
        inner = batched_policy(self.inner, n, nthread=nthread)
        if isinstance(inner, LoopedPolicy):
            return LoopedPolicy([copies(self)() for _ in range(n)])
        return BatchedGovernor(inner, self.margin, self.name)


class BatchedGovernor(BatchPolicy):
    """N reference governors: each run's reference projected at its believed obstacle.

    Parameters
    ----------
    inner : BatchPolicy
        The inner controllers' batched policy (it must take one reference per run, as
        :class:`controllers.lti.batched.BatchedLTI` does).
    margin : float
        Projection margin m [m].
    name : str
        Controller name.

    """

    def __init__(self, inner: BatchPolicy, margin: float, name: str) -> None:
        self.inner, self.margin, self.name = inner, margin, name
        self.command_level = inner.command_level
        self.diagnostics, self.safety_kind = inner.diagnostics, inner.safety_kind

    def reset(self, contexts: Sequence[ControllerContext]) -> None:  # noqa: D102
        projected = []
        for ctx in contexts:
            bar = ctx.barrier
            traj = project_reference(ctx.reference, np.asarray(bar.centre, dtype=float),
                                     bar.ring_radius, self.margin, ctx.dt)
            projected.append(dataclasses.replace(ctx, reference=traj))
        super().reset(projected)
        self.inner.reset(projected)
        self.cpu_s = self.inner.cpu_s

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        return self.inner.step(k, meas)

    def diagnose(self, out: Array) -> None:  # noqa: D102
        self.inner.diagnose(out)
