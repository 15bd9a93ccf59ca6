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


#: the table the arm stands on is the model's floor, z = 0 (its base plate sits on it)
TABLE_Z = 0.0
#: joint-space spacing [rad] at which a commanded path is sampled for the table check
PATH_SAMPLE_RAD = 0.05


class TableWorkspace:
    """The arm must not be commanded into the table it stands on.

    Joint limits alone allow it: e.g. q = (0, 1.5, 1.4, -1.7) puts the forearm 10 cm under the
    table, and the MuJoCo arm driven there was pushed 0.285 rad past joint 3's limit by the contact
    (measured; a real arm stalls against the table at full current). The height of a pose is the
    lowest of joint 3, joint 4 and the tool centre (:func:`~teachbot.robots.arm.kinematics.fk_points`);
    it must be at least ``clearance`` above the table at every point of the joint-space path to a
    target, sampled every :data:`PATH_SAMPLE_RAD`. A pose that is already lower (after a collision,
    or sag) may move, but never lower than it is.
    """

    def __init__(self, clearance: float = 0.0, table_z: float = TABLE_Z, sample_rad: float = PATH_SAMPLE_RAD):
        if not (
            np.isfinite(clearance) and np.isfinite(table_z) and np.isfinite(sample_rad) and sample_rad > 0
        ):
            raise ValueError(
                f"TableWorkspace: clearance {clearance}, table_z {table_z}, sample_rad {sample_rad} must be "
                "finite (sample_rad > 0)"
            )
        self.min_z, self.sample_rad = float(table_z + clearance), float(sample_rad)

    def height(self, q: np.ndarray) -> np.ndarray:
        """The lowest of joint 3, joint 4 and the tool [m] for joint angles q (..., 4) -> (...)."""
        from teachbot.robots.arm.kinematics import fk_points

        return fk_points(np.asarray(q, float))[..., 1:, 2].min(axis=-1)

    def _samples(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        n = max(1, int(np.ceil(float(np.max(np.abs(end - start), initial=0.0)) / self.sample_rad)))
        f = np.arange(1, n + 1)[:, None] / n
        return start + f * (end - start)

    def first_violation(self, start: np.ndarray, waypoints: np.ndarray) -> tuple[int, float] | None:
        """(index of the first waypoint whose segment dips too low, the lowest height on it) or None."""
        prev = np.asarray(start, float)
        floor = min(self.min_z, float(self.height(prev)) - 1e-9)  # already low: never lower than now
        for k, w in enumerate(np.asarray(waypoints, float).reshape(-1, prev.shape[-1])):
            h = float(self.height(self._samples(prev, w)).min())
            if h < floor:
                return k, h
            prev = w
        return None

    def limit(self, current: np.ndarray, target: np.ndarray, iters: int = 12) -> np.ndarray:
        """The farthest point from ``current`` towards ``target`` (joint-space straight line) whose
        path stays clear (bisection on the fraction; ``current`` itself if no step is clear)."""
        c, t = np.asarray(current, float), np.asarray(target, float)
        if self.first_violation(c, t[None]) is None:
            return t
        lo, hi = 0.0, 1.0
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if self.first_violation(c, (c + mid * (t - c))[None]) is None:
                lo = mid
            else:
                hi = mid
        return c + lo * (t - c)


#: the OpenMANIPULATOR-X on its table (tasks and servers use this one)
ARM_TABLE = TableWorkspace()
