"""Where is the goal? The goal image's tool position, calibrated on the arm's own camera frames.

``teach``'s default reward (``goal_space="tool"`` of ``arm-reach-image``) is the distance from the
tool to the goal, with the two ends measured differently:

* the **tool** comes from the arm's joint readings through its kinematics
  (:func:`teachbot.robots.arm.kinematics.fk`), as any arm controller knows where its tool is;
* the **goal** comes from the goal image only: the pre-trained arm base (:mod:`teachbot.perception.pretrain`)
  turns every frame into a 64-value pose bottleneck ``z`` and a tool estimate ``p(z)``, and this
  module refines the estimate of the goal image with every frame the arm has seen of itself.

The refinement is a locally weighted regression of the base's error. Each frame the robot
sees gives a pair (``z``, tool from its joints); the residuals ``fk(q) - p(z)`` of the ``k`` frames
nearest to the goal image in ``z`` (tricube weights on the distance) are fitted by ridge
regression on ``z`` and evaluated at the goal image: ``goal = p(z_goal) + r(z_goal)``. With no
frames it is the base's own estimate; the ridge pulls the correction to zero where the frames are
few. As the learner moves toward the estimate, frames near the goal accumulate and the estimate
sharpens: on eight goals over the front workspace the base alone is 2-8 cm off, the refined
estimate 0.2-1.8 cm after the arm has looked around the estimate three times
(docs/reproduction/teaching-real-robots.md).

Why not the embedding distance of the paper: within 8 cm of a goal turned far about joint 1 the
video-trained embedding orders poses by true distance with Spearman 0.0-0.73, and a whole-arm
embedding is capped at 0.31-0.89 by the elbow's redundancy; the learner follows such a cost to a
minimum that is not the goal. The tool-space reward has the goal estimate's error as its only
error. The true goal position (``goal.json``) is never read here.

Frames are shared through a file (``path``, an ``.npz`` in the run folder): the training and the
evaluation env of a run (and a resumed run) add their frames to one memory, under an ``flock``.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.io import atomic_savez

#: frames nearest to the goal image (in the base's bottleneck) that the local fit uses
NEIGHBOURS = 64
#: ridge penalty of the local fit's slopes (inputs in metres, 64 neighbours: 1e-2 lets the slope follow
#: the data once they spread over a few cm, and holds it at zero while they do not)
RIDGE = 1e-2
#: frames kept (the oldest go first); 20,000 x 67 float32 values = 5 MB
MAX_FRAMES = 20_000


def local_fit(
    z: np.ndarray,
    y: np.ndarray,
    z0: np.ndarray,
    k: int = NEIGHBOURS,
    ridge: float = RIDGE,
) -> np.ndarray:
    """Locally weighted ridge regression of ``y`` (N, D) on ``z`` (N, F), evaluated at ``z0`` (F,).

    The ``k`` rows nearest to ``z0`` get tricube weights ``(1 - (d / d_k)^3)^3`` (+1e-3, so the
    farthest still counts); the intercept is not penalised. Zeros (D,) with no rows."""
    z, y, z0 = np.asarray(z, np.float64), np.asarray(y, np.float64), np.asarray(z0, np.float64)
    if len(z) == 0:
        return np.zeros(y.shape[1] if y.ndim == 2 else 0)
    d = np.linalg.norm(z - z0, axis=1)
    idx = np.argsort(d, kind="stable")[: min(k, len(z))]
    h = float(d[idx[-1]]) + 1e-9
    w = (1.0 - np.clip(d[idx] / h, 0.0, 1.0) ** 3) ** 3 + 1e-3
    zb = np.c_[z[idx] - z0, np.ones(len(idx))]  # centred at z0: the intercept is the value there
    a = zb.T @ (zb * w[:, None])
    a[:-1, :-1] += ridge * np.eye(zb.shape[1] - 1)
    coef = np.linalg.lstsq(a, zb.T @ (y[idx] * w[:, None]), rcond=None)[0]
    return np.asarray(coef[-1])


def pose_points(q: np.ndarray) -> np.ndarray:
    """Joint angles (..., 4) -> the 9 pose values the arm base estimates: joint 3, joint 4, tool [m]."""
    from teachbot.robots.arm.kinematics import fk_points

    q = np.asarray(q, np.float64)
    return fk_points(q)[..., 1:, :].reshape(*q.shape[:-1], 9)


class ToolGoalCalibration:
    """The arm pose in the goal image (joint 3, joint 4, tool [m]), refined by the robot's own
    (frame, joint-reading) pairs.

    ``trunk``: the :class:`~teachbot.perception.pretrain.ArmKeypointNet` (frozen base of an
    ``arm`` embedding model). ``path``: the shared memory file (None: this object's memory only).
    """

    def __init__(self, trunk: Any, path: str | Path | None = None, k: int = NEIGHBOURS, ridge: float = RIDGE):
        from teachbot.perception.pretrain import POSE_SCALE

        self.trunk = trunk.eval()
        self.scale = float(POSE_SCALE)
        self.path = Path(path) if path is not None else None
        self.k, self.ridge = int(k), float(ridge)
        self.truth = np.zeros((0, 9), np.float32)  # the pose from the joint readings
        self.base = np.zeros((0, 9), np.float32)  # the base's estimate of it from the frame
        self._new: list[tuple[np.ndarray, np.ndarray]] = []
        self.base_goal: np.ndarray | None = None
        self.estimate: np.ndarray | None = None

    @torch.no_grad()
    def features(self, frames: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 frames -> the base's pose estimate (B, 9) [m]."""
        from teachbot.perception.triplets import to_tensor
        from teachbot.perception.video import resize_frame

        f = np.asarray(frames, np.uint8)
        f = np.stack([resize_frame(x, 64) for x in (f if f.ndim == 4 else f[None])])
        return (self.trunk(to_tensor(f)) / self.scale).numpy().astype(np.float32)

    def set_goal(self, goal_frame: np.ndarray) -> np.ndarray:
        self.base_goal = self.features(goal_frame)[0]
        return self.refine()

    def add(self, frame: np.ndarray, joints: np.ndarray) -> None:
        """One frame of the robot and its joint readings (kept until :meth:`sync`)."""
        t = pose_points(np.asarray(joints, np.float64).reshape(4)).astype(np.float32)
        b = self.features(frame)[0]
        if np.all(np.isfinite(t)) and np.all(np.isfinite(b)):
            self._new.append((t, b))

    def sync(self) -> None:
        """Merge this object's new pairs with the shared file's (under an flock) and write it back."""
        new = self._new
        self._new = []
        nt, nb = (np.stack(c) for c in zip(*new)) if new else (self.truth[:0], self.base[:0])
        if self.path is None:
            self.truth = np.r_[self.truth, nt][-MAX_FRAMES:]
            self.base = np.r_[self.base, nb][-MAX_FRAMES:]
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            t, b = self.truth[:0], self.base[:0]
            if self.path.is_file():
                try:
                    with np.load(self.path, allow_pickle=False) as d:
                        t, b = d["pose"], d["base"]
                except (OSError, ValueError, KeyError) as e:
                    raise ValueError(
                        f"calibration file {str(self.path)!r} is unreadable ({e}); remove it to start afresh"
                    ) from None
                if t.shape[1:] != (9,) or b.shape != t.shape:
                    raise ValueError(
                        f"calibration file {str(self.path)!r} holds arrays {t.shape} / {b.shape}, not (N, 9): "
                        "it was not written by this version (remove it)"
                    )
            t = np.r_[t, nt][-MAX_FRAMES:].astype(np.float32)
            b = np.r_[b, nb][-MAX_FRAMES:].astype(np.float32)
            if len(nt):
                atomic_savez(self.path, pose=t, base=b)
            self.truth, self.base = t, b
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def refine(self) -> np.ndarray:
        """The goal image's arm pose (9 values [m]) from the pairs so far (the base's with none)."""
        assert self.base_goal is not None, "set_goal first"
        goal = self.base_goal.astype(np.float64)
        if len(self.truth) >= 8:
            goal = goal + local_fit(self.base, self.truth - self.base, self.base_goal, self.k, self.ridge)
        self.estimate = goal
        return goal

    @property
    def tool(self) -> np.ndarray:
        """The goal's tool position [m] (the last 3 of :meth:`refine`'s values)."""
        assert self.estimate is not None, "set_goal first"
        return self.estimate[6:9]

    def __len__(self) -> int:
        return len(self.truth) + len(self._new)
