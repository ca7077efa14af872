"""The one context builder: what each run's controller may know, and nothing more."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from controllers.base import ControllerContext
from testbed.arm.kinematics import Barrier
from testbed.arm.model import CONTROL_PERIOD_S, JOINTS, NominalArm
from testbed.arm.reference import JointTrajectory
from testbed.runner.plant import nominal_arm_model
from testbed.scenarios import Realization, Scenario


def make_contexts(scenario: Scenario, realizations: Sequence[Realization],
                  traj: JointTrajectory, model: mujoco.MjModel) -> list[ControllerContext]:
    """What each run's controller may know: nominal arm, reference, believed obstacle, limits.

    Parameters
    ----------
    scenario : Scenario
        The experiment (obstacle size, torque limits).
    realizations : sequence of Realization
        One per run; only the *believed* obstacle centre is passed on.
    traj : JointTrajectory
        The reference (shared).
    model : mujoco.MjModel
        A plant of the scenario, for the servo command range [rad/s].

    """
    nominal = NominalArm(nominal_arm_model(scenario))  # shared: its methods copy what they return
    velocity = np.array([model.actuator(j).ctrlrange[1] for j in JOINTS])
    return [
        ControllerContext(
            dt=CONTROL_PERIOD_S, reference=traj, nominal=nominal,
            barrier=Barrier(centre=(float(r.obstacle_belief[0]), float(r.obstacle_belief[1])),
                            radius=scenario.obstacle.radius,
                            safety_distance=scenario.obstacle.safety_distance),
            torque_limits=np.array(scenario.actuation.torque_limits), velocity_limits=velocity,
        )
        for r in realizations
    ]
