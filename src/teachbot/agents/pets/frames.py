"""Model-state frames of the ``pets`` agent: what the ensemble sees and predicts.

PETS (Chua et al. 2018, App. A, the code's ``obs_preproc``) feeds its model a preprocessed state
in which coordinates the dynamics are invariant to are dropped (HalfCheetah: the root x position)
and angles are replaced by sin/cos. This module is that hook for teachbot's envs:

* ``raw`` (default): the model state is ``[observation, achieved_goal]`` and every entry is an
  input of the networks (the agent as it always was);
* ``arm_yaw``: the 4-joint arm of ``arm-reach`` (observation = 4 joint angles + 4 velocities,
  achieved goal = tool xyz) in the frame that turns with joint 1. Its dynamics are invariant to
  the base angle q1 (joint 1 is a vertical axis: gravity and the other joints' motion do not
  depend on it), and the tool position is its rotation by q1 of the tool in that frame:
  ``x = rho cos q1 - l sin q1, y = rho sin q1 + l cos q1`` with ``rho`` the radial and ``l`` the
  lateral (measured up to ~5 mm while joint 1 moves) tool coordinate, ``z`` unchanged. The model
  state is ``[q1..q4, dq1..dq4, rho, l, z]`` (11-d, like ``raw``) and q1 is *not a network input*
  (its weights in the first layer are zero; training inputs are constant in that column): the
  networks predict every change from rotation-invariant inputs, so what one azimuth taught holds
  at every other (Teaching Real Robots §2.5 plans in joint space; this is a departure in what the model
  sees, not in what it predicts or how the planner uses it). Measured effect in docs/reproduction/teaching-real-robots.md.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from torch import Tensor

Frame = Literal["raw", "arm_yaw"]
FRAMES: tuple[str, ...] = ("raw", "arm_yaw")


def check_frame(frame: str, obs_dim: int, goal_dim: int) -> None:
    """A clear error when ``frame`` does not fit the env's observation / goal sizes."""
    if frame not in FRAMES:
        raise ValueError(f"state_frame={frame!r}: one of {', '.join(FRAMES)}")
    if frame == "arm_yaw" and (obs_dim != 8 or goal_dim != 3):
        raise ValueError(
            f"state_frame='arm_yaw' needs the arm's 8-d observation (4 angles + 4 velocities) and 3-d "
            f"goal, got observation {obs_dim}-d and goal {goal_dim}-d"
        )


def encode(frame: str, o: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Model states from observations (..., O) and achieved goals (..., G)."""
    if frame == "raw":
        return np.concatenate([o, g], -1).astype(np.float32)
    q1 = o[..., :1].astype(np.float64)
    c, s = np.cos(q1), np.sin(q1)
    x, y, z = g[..., 0:1], g[..., 1:2], g[..., 2:3]
    rho, lat = x * c + y * s, -x * s + y * c
    return np.concatenate([o, rho, lat, z], -1).astype(np.float32)


def decode_goal(frame: str, states: Tensor, goal_dim: int) -> Tensor:
    """The achieved goal (..., G) of model states (..., S) (torch, differentiable, any device)."""
    if frame == "raw":
        return states[..., -goal_dim:]
    q1, rho, lat, z = states[..., 0], states[..., 8], states[..., 9], states[..., 10]
    c, s = torch.cos(q1), torch.sin(q1)
    return torch.stack([rho * c - lat * s, rho * s + lat * c, z], -1)


def dropped_inputs(frame: str) -> tuple[int, ...]:
    """Model-state entries that are not network inputs (their changes are still predicted)."""
    return (0,) if frame == "arm_yaw" else ()
