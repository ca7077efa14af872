"""The type aliases of the project: one name for each meaning."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

#: A float64 array (joint angles [rad], positions [m], commands, ...; units where it is used).
Array = NDArray[np.float64]
#: The level a controller commands: joint velocities to the servos, or joint torques.
CommandLevel = Literal["velocity", "torque"]
