"""The goal image's tool position, refined on the robot's own frames (teachbot.perception.calibrate),
and arm-reach-image's tool-space reward built on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from teachbot.perception.calibrate import ToolGoalCalibration, local_fit


def test_local_fit_recovers_a_linear_map_exactly():
    rng = np.random.default_rng(0)
    z = rng.normal(size=(200, 5))
    a, b = rng.normal(size=(5, 3)), np.array([0.1, -0.2, 0.3])
    y = z @ a + b
    z0 = rng.normal(size=5)
    assert local_fit(z, y, z0, k=40, ridge=1e-9) == pytest.approx(z0 @ a + b, abs=1e-6)


def test_local_fit_by_hand_one_feature():
    # two neighbours of z0 = 0 at distance 1 and 2: tricube weights (1-(1/2)^3)^3 + 1e-3 and 1e-3;
    # with a huge ridge the slope vanishes and the value is the weighted mean of y
    z = np.array([[1.0], [2.0], [10.0]])
    y = np.array([[3.0], [5.0], [100.0]])
    w1, w2 = (1 - 0.125) ** 3 + 1e-3, 1e-3
    got = local_fit(z, y, np.zeros(1), k=2, ridge=1e12)
    assert got == pytest.approx([(w1 * 3 + w2 * 5) / (w1 + w2)], rel=1e-6)
    # no ridge: the line through (1, 3) and (2, 5) evaluated at 0
    assert local_fit(z, y, np.zeros(1), k=2, ridge=0.0) == pytest.approx([1.0])
    assert local_fit(np.zeros((0, 1)), np.zeros((0, 3)), np.zeros(1)).shape == (3,)


class FakeTrunk(nn.Module):
    """A stand-in for the arm base: bottleneck = mean colour (3 values) x 2; pose = tool 0.5 dm off."""

    n_keypoints = 6

    def keypoints(self, x: torch.Tensor) -> torch.Tensor:
        m = x.mean(dim=(2, 3))
        return torch.cat([m, 2 * m], dim=1)

    def pose(self, z: torch.Tensor) -> torch.Tensor:
        out = torch.zeros(len(z), 9)
        out[:, 6:9] = z[:, :3] * 10.0 + 0.5  # decimetres: the base is 5 cm off on every axis
        return out


def frame(c: np.ndarray) -> np.ndarray:
    return np.broadcast_to((np.asarray(c) * 255).astype(np.uint8), (64, 64, 3)).copy()


def test_the_goal_estimate_moves_from_the_base_to_the_frames_truth(tmp_path):
    cal = ToolGoalCalibration(FakeTrunk(), tmp_path / "cal.npz", k=32, ridge=1e-6)
    goal_colour = np.array([0.2, 0.4, 0.6])
    base_only = cal.set_goal(frame(goal_colour))
    assert base_only == pytest.approx(goal_colour + 0.05, abs=3e-3)  # the base's 5 cm bias, 8-bit colour
    rng = np.random.default_rng(1)
    for _ in range(60):  # frames around the goal; the joints say the tool is at the colour itself
        c = np.clip(goal_colour + rng.uniform(-0.1, 0.1, 3), 0, 1)
        q = np.round(c * 255) / 255
        cal.add(frame(c), q)
    cal.sync()
    assert cal.refine() == pytest.approx(goal_colour, abs=3e-3)  # the bias is calibrated away
    # a second env of the run shares the file: it sees the same frames, without duplicates
    other = ToolGoalCalibration(FakeTrunk(), tmp_path / "cal.npz", k=32, ridge=1e-6)
    other.set_goal(frame(goal_colour))
    other.sync()
    assert len(other) == 60 and other.refine() == pytest.approx(cal.estimate)
    other.add(frame(goal_colour), goal_colour)
    other.sync()
    cal.sync()
    assert len(cal) == 61 == len(other)


def test_a_corrupt_or_foreign_calibration_file_is_named(tmp_path):
    bad = tmp_path / "cal.npz"
    bad.write_bytes(b"not an npz")
    cal = ToolGoalCalibration(FakeTrunk(), bad)
    cal.add(frame(np.array([0.1, 0.2, 0.3])), np.zeros(3))
    with pytest.raises(ValueError, match="cal.npz.*unreadable"):
        cal.sync()
    np.savez(bad, z=np.zeros((2, 4)), tool=np.zeros((2, 3)), base=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="another perception model"):
        cal.sync()


def test_nan_joint_readings_are_not_kept(tmp_path):
    cal = ToolGoalCalibration(FakeTrunk(), None)
    cal.add(frame(np.array([0.1, 0.2, 0.3])), np.array([np.nan, 0.0, 0.0]))
    cal.sync()
    assert len(cal) == 0


def test_arm_reach_image_tool_space(tmp_path):
    """The achieved goal is fk(joint readings), the desired goal the image's estimate; the reward is
    minus their distance; frames accumulate in the file and the estimate is redone at each reset."""
    from teachbot.perception.model import EmbeddingConfig, build_model, save_model
    from teachbot.registry import make_env
    from teachbot.robots.arm.kinematics import fk

    model = save_model(
        tmp_path / "m.pt", build_model(EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False))
    )
    path = tmp_path / "cal.npz"
    env = make_env("arm-reach-image", model=str(model), goal_space="tool", calibration=str(path), reward="distance")
    obs, _ = env.reset(seed=0)
    assert obs["achieved_goal"].shape == (3,) == obs["desired_goal"].shape
    first = obs["desired_goal"].copy()
    q = env.unwrapped.robot.read().positions
    assert obs["achieved_goal"] == pytest.approx(fk(q), abs=1e-6)
    for _ in range(12):
        obs, r, *_, info = env.step(env.action_space.sample())
        d = np.linalg.norm(obs["achieved_goal"].astype(float) - obs["desired_goal"].astype(float))
        assert r == pytest.approx(-d, abs=1e-5) and info["goal_estimate"] == pytest.approx(first)
    env.reset(seed=1)
    with np.load(path) as f:
        assert len(f["z"]) == 13  # the first reset's frame and 12 steps
    assert not np.allclose(env.unwrapped.task.goal, first)  # re-estimated from the frames
    env.close()
    with pytest.raises(ValueError, match="goal_space='tool' needs a perception model with base=arm"):
        make_env("arm-reach-image", goal_space="tool")
    with pytest.raises(ValueError, match="goal_space='joint'"):
        make_env("arm-reach-image", model=str(model), goal_space="joint")
