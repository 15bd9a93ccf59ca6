"""Where is the goal? The arm pose in the goal image, found among the arm's own camera frames.

``teach``'s default goals (``goal_space="pose"`` of ``arm-reach-image``) are two arm poses (joint 3,
joint 4 and the tool, 9 values [m]) measured differently; its reward is minus the distance between
their tool points:

* the arm's **current pose** comes from its joint readings through its kinematics
  (:func:`teachbot.robots.arm.kinematics.fk_points`), as any arm controller knows where its links are;
* the **goal pose** comes from the goal image only, in two steps:

  1. *coarse*: the pre-trained arm base (:mod:`teachbot.perception.pretrain`) reads the pose in the
     goal image (2-8 cm off at the tool, the shipped base on goals over the front workspace);
  2. *fine*: every frame the arm sees of itself is kept with its pose from the joint readings. Of
     the frames whose base estimate of the tool lies within ``GATE`` of the goal image's, the one
     that looks most like the goal image (the smallest distance between blurred
     ``THUMB`` x ``THUMB`` thumbnails) gives the goal: its pose. With no such frame, the base's estimate.

The learner is sent to the estimate, and in training half the time near it (``explore`` of the
env): the frames there let a closer match be found, so the estimate walks to the goal. In a probe
on eight development goals (the arm looking around the estimate six times, 60 frames each) the
base alone was 2.1-7.7 cm off, the matched pose 0.1-1.6 cm (median 0.5 cm). Pixel matching against
the arm's own frames assumes the goal photo comes from the same camera and scene as the frames
(the normal case: the user photographs the arm where it works); the gate keeps a frame that looks
alike but sits far away from winning.

Why not the paper's embedding distance or a calibrated regressor: within 8 cm of a goal turned far
about joint 1 the video-trained embedding orders poses by true distance with Spearman 0.0-0.73,
and the base's error varies from pose to pose by centimetres, so no regression on its outputs can
correct it (measured: a locally weighted fit of its residuals made a 0.8 cm estimate 4.4 cm).
The true goal position (``goal.json``) is never read here.

Frames are shared through a file (``path``, an ``.npz`` in the run folder): the training and the
evaluation env of a run add their frames to one memory, under an ``flock``.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.io import atomic_savez

#: thumbnail side [px] and blur [px] of the pixel match (64 px frames; the blur widens the basin)
THUMB, BLUR = 24, 1.0
#: frames whose base tool estimate is farther than this [m] from the goal image's are not matched
GATE = 0.08
#: [rad] the Gauss-Newton step's Jacobian is regressed from frames this close to the best one (per joint),
#: and the step is at most MAX_STEP per joint
STEP_REGION, MAX_STEP = 0.15, 0.1
#: frames kept (the oldest go first); 20,000 x (1,728 + 72) bytes = 36 MB
MAX_FRAMES = 20_000


def pose_points(q: np.ndarray) -> np.ndarray:
    """Joint angles (..., 4) -> the 9 pose values the arm base estimates: joint 3, joint 4, tool [m]."""
    from teachbot.robots.arm.kinematics import fk_points

    q = np.asarray(q, np.float64)
    return fk_points(q)[..., 1:, :].reshape(*q.shape[:-1], 9)


def thumbnail(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (THUMB, THUMB, 3) uint8 (area resize of the square centre crop)."""
    import cv2

    from teachbot.perception.video import resize_frame

    return cv2.resize(
        resize_frame(np.asarray(frame, np.uint8), 64), (THUMB, THUMB), interpolation=cv2.INTER_AREA
    )


def blurred(thumbs: np.ndarray) -> np.ndarray:
    """(N, T, T, 3) uint8 thumbnails -> (N, T*T*3) float32, Gaussian-blurred by BLUR px."""
    import cv2

    t = np.asarray(thumbs, np.float32)
    if len(t) == 0:
        return t.reshape(0, THUMB * THUMB * 3)
    out = np.stack([cv2.GaussianBlur(x, (0, 0), BLUR) for x in t]) if BLUR else t
    return out.reshape(len(t), -1)


class ToolGoalCalibration:
    """The arm pose in the goal image (9 values [m]): the base's estimate, then the best-matching
    frame of the robot's own (frame, joint-reading) pairs.

    ``trunk``: the :class:`~teachbot.perception.pretrain.ArmKeypointNet` (frozen base of an
    ``arm`` embedding model). ``path``: the shared memory file (None: this object's memory only).
    """

    def __init__(self, trunk: Any, path: str | Path | None = None, gate: float = GATE):
        from teachbot.perception.pretrain import POSE_SCALE

        self.trunk = trunk.eval()
        self.scale = float(POSE_SCALE)
        self.path = Path(path) if path is not None else None
        self.gate = float(gate)
        self.joints = np.zeros((0, 4), np.float32)  # the joint readings
        self.pose = np.zeros((0, 9), np.float32)  # from the joint readings
        self.base = np.zeros((0, 9), np.float32)  # the base's estimate from the frame
        self.thumbs = np.zeros((0, THUMB, THUMB, 3), np.uint8)
        self._blurred = np.zeros((0, THUMB * THUMB * 3), np.float32)
        self._new: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.base_goal: np.ndarray | None = None
        self.goal_thumb: np.ndarray | None = None
        self.estimate: np.ndarray | None = None
        self.match: dict[str, float] = {}
        self.proposal: np.ndarray | None = None  # joint angles to look at next (a Gauss-Newton step)

    @torch.no_grad()
    def features(self, frames: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) or (H, W, 3) uint8 frames -> the base's pose estimate (B, 9) [m]."""
        from teachbot.perception.triplets import to_tensor
        from teachbot.perception.video import resize_frame

        f = np.asarray(frames, np.uint8)
        f = np.stack([resize_frame(x, 64) for x in (f if f.ndim == 4 else f[None])])
        return (self.trunk(to_tensor(f)) / self.scale).numpy().astype(np.float32)

    def set_goal(self, goal_frame: np.ndarray) -> np.ndarray:
        self.base_goal = self.features(goal_frame)[0]
        self.goal_thumb = blurred(thumbnail(goal_frame)[None])[0]
        return self.refine()

    def add(self, frame: np.ndarray, joints: np.ndarray) -> None:
        """One frame of the robot and its joint readings (kept until :meth:`sync`)."""
        q = np.asarray(joints, np.float64).reshape(4)
        p = pose_points(q).astype(np.float32)
        b = self.features(frame)[0]
        if np.all(np.isfinite(p)) and np.all(np.isfinite(b)):
            self._new.append((q.astype(np.float32), p, b, thumbnail(frame)))

    def sync(self) -> None:
        """Merge this object's new frames with the shared file's (under an flock) and write it back."""
        new = self._new
        self._new = []
        if new:
            nj, nq, nb, nt = (np.stack(c) for c in zip(*new))
        else:
            nj, nq, nb, nt = self.joints[:0], self.pose[:0], self.base[:0], self.thumbs[:0]
        if self.path is None:
            self._keep(
                np.r_[self.joints, nj], np.r_[self.pose, nq], np.r_[self.base, nb], np.r_[self.thumbs, nt]
            )
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            j, q, b, t = self.joints[:0], self.pose[:0], self.base[:0], self.thumbs[:0]
            if self.path.is_file():
                try:
                    with np.load(self.path, allow_pickle=False) as d:
                        j, q, b, t = d["joints"], d["pose"], d["base"], d["thumbs"]
                except (OSError, ValueError, KeyError) as e:
                    raise ValueError(
                        f"calibration file {str(self.path)!r} is unreadable ({e}); remove it to start afresh"
                    ) from None
                if (
                    q.shape[1:] != (9,)
                    or b.shape != q.shape
                    or t.shape[1:] != (THUMB, THUMB, 3)
                    or j.shape != (len(q), 4)
                ):
                    raise ValueError(
                        f"calibration file {str(self.path)!r} holds arrays {q.shape} / {b.shape} / {t.shape}, "
                        f"not (N, 9) / (N, 9) / (N, {THUMB}, {THUMB}, 3): not written by this version (remove it)"
                    )
            j, q, b, t = np.r_[j, nj], np.r_[q, nq], np.r_[b, nb], np.r_[t, nt]
            if len(nq):
                m = slice(-MAX_FRAMES, None)
                atomic_savez(self.path, joints=j[m], pose=q[m], base=b[m], thumbs=t[m])
            self._keep(j, q, b, t)
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def _keep(self, j: np.ndarray, q: np.ndarray, b: np.ndarray, t: np.ndarray) -> None:
        """Hold the merged memory; blur only the thumbnails not held before (the file only grows)."""
        n = len(self.thumbs)
        if n <= len(t) and np.array_equal(t[:n], self.thumbs):
            blur = np.r_[self._blurred, blurred(t[n:])]
        else:  # the file was cut to MAX_FRAMES by another env: blur it all again
            blur = blurred(t)
        self._blurred = blur[-MAX_FRAMES:]
        self.joints = j.astype(np.float32)[-MAX_FRAMES:]
        self.pose = q.astype(np.float32)[-MAX_FRAMES:]
        self.base = b.astype(np.float32)[-MAX_FRAMES:]
        self.thumbs = t[-MAX_FRAMES:]

    def refine(self) -> np.ndarray:
        """The goal image's arm pose (9 values [m]) from the frames so far (the base's with none):
        the pose of the best-matching frame; also sets :attr:`proposal`, the joint angles to look at
        next (:meth:`gauss_newton` from that frame, or None)."""
        assert self.base_goal is not None and self.goal_thumb is not None, "set_goal first"
        goal = self.base_goal.astype(np.float64)
        self.match = {"frames": float(len(self.pose)), "gated": 0.0}
        self.proposal = None
        if len(self.pose):
            near = np.linalg.norm(self.base[:, 6:9] - self.base_goal[6:9], axis=1) <= self.gate
            if near.any():
                idx = np.flatnonzero(near)
                d = np.linalg.norm(self._blurred[idx] - self.goal_thumb, axis=1)
                best = int(idx[int(np.argmin(d))])
                goal = self.pose[best].astype(np.float64)
                self.match = {
                    "frames": float(len(self.pose)),
                    "gated": float(len(idx)),
                    "pixel_distance": float(d.min()),
                }
                self.proposal = self.gauss_newton(best, idx)
        self.estimate = goal
        return goal

    def gauss_newton(self, best: int, idx: np.ndarray) -> np.ndarray | None:
        """One damped Gauss-Newton step on the thumbnail distance from frame ``best``: the image's
        Jacobian in the joints is regressed from the frames (of ``idx``) within STEP_REGION rad of
        it; the step is at most MAX_STEP rad. None with fewer than 6 such frames."""
        qb, tb = self.joints[best].astype(np.float64), self._blurred[best].astype(np.float64)
        dq = self.joints[idx].astype(np.float64) - qb
        close = np.abs(dq).max(axis=1) <= STEP_REGION
        close &= idx != best
        if close.sum() < 6:
            return None
        dt = self._blurred[idx[close]].astype(np.float64) - tb
        jac = np.linalg.lstsq(dq[close], dt, rcond=None)[0].T  # (pixels, 4)
        jtj = jac.T @ jac
        damp = 1e-2 * np.trace(jtj) / 4 + 1e-9
        step = np.linalg.solve(jtj + damp * np.eye(4), jac.T @ (self.goal_thumb - tb))
        n = float(np.abs(step).max())
        return qb + step * min(1.0, MAX_STEP / max(n, 1e-12))

    @property
    def tool(self) -> np.ndarray:
        """The goal's tool position [m] (the last 3 of :meth:`refine`'s values)."""
        assert self.estimate is not None, "set_goal first"
        return self.estimate[6:9]

    def __len__(self) -> int:
        return len(self.pose) + len(self._new)
