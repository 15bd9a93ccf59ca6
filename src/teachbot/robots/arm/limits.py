"""The OpenMANIPULATOR-X's safety limits, declared by the robot (tasks never redefine them).

Joint ranges are the model's (:data:`~teachbot.robots.arm.model.JOINT_LOW` / ``JOINT_HIGH``, radians);
the effort lockdown is in N m. The maximum change per command is the task's action scale (a policy's
action units), so :func:`arm_safety` takes it as an argument.
"""

from __future__ import annotations

import numpy as np

from teachbot.robots.arm.model import FORCE_LIMIT, JOINT_HIGH, JOINT_LOW
from teachbot.safety import SafetyLayer, SafetyLimits

# An effort reading above the XM430's 4.1 N m stall torque is impossible for a healthy servo
# (MuJoCo clamps it), so in sim the lockdown trips only on a broken (e.g. non-finite) reading;
# on hardware drivers it is the over-current lockdown.
EFFORT_LIMIT = FORCE_LIMIT + 0.1


def arm_safety(action_scale: float, effort_limit: float | None = EFFORT_LIMIT) -> SafetyLayer:
    """Joint ranges, max change per command = action_scale, effort lockdown."""
    eff = None if effort_limit is None else np.full(4, float(effort_limit))
    return SafetyLayer(
        SafetyLimits(JOINT_LOW.copy(), JOINT_HIGH.copy(), np.full(4, float(action_scale)), eff)
    )
