"""The goal image's tool position, refined on the robot's own frames (teachbot.perception.calibrate),
and arm-reach-image's tool-space reward built on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from teachbot.perception.calibrate import ToolGoalCalibration


class FakeTrunk(nn.Module):
    """A stand-in for the arm base: its 9 pose values are the mean colour (3 values) x 3 in dm, 0.5 dm off."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.mean(dim=(2, 3)).repeat(1, 3) * 10.0 + 0.5


def frame(c: np.ndarray) -> np.ndarray:
    return np.broadcast_to((np.asarray(c) * 255).astype(np.uint8), (64, 64, 3)).copy()


def test_the_goal_is_the_pose_of_the_best_matching_frame_near_the_base_estimate(tmp_path, monkeypatch):
    import teachbot.perception.calibrate as calibrate

    # the joints "are" the colour: pose_points(q) = (q[:3], q[:3], q[:3])
    monkeypatch.setattr(calibrate, "pose_points", lambda q: np.tile(np.asarray(q, float)[:3], 3))
    cal = ToolGoalCalibration(FakeTrunk(), tmp_path / "cal.npz", gate=0.08)
    goal_colour = np.array([0.2, 0.4, 0.6])
    base_only = cal.set_goal(frame(goal_colour))
    assert base_only == pytest.approx(
        np.tile(goal_colour + 0.05, 3), abs=3e-3
    )  # no frames: the base, 5 cm off
    near = goal_colour + np.array([0.01, -0.01, 0.0])  # looks almost like the goal image
    far = goal_colour + np.array([0.3, 0.0, 0.0])  # its base estimate is outside the gate
    for c in (goal_colour + 0.03, near, goal_colour - 0.04, far):
        cal.add(frame(c), np.r_[c, 0.0])
    cal.sync()
    assert cal.refine() == pytest.approx(np.tile(np.round(near * 255) / 255, 3), abs=5e-3)
    assert cal.match["gated"] == 3 and cal.tool == pytest.approx(near, abs=5e-3)
    # a second env of the run shares the file: it sees the same frames, without duplicates
    other = ToolGoalCalibration(FakeTrunk(), tmp_path / "cal.npz")
    other.set_goal(frame(goal_colour))
    other.sync()
    assert len(other) == 4 and other.refine() == pytest.approx(cal.estimate)
    other.add(frame(goal_colour), np.r_[goal_colour, 0.0])  # the goal pose itself, seen by the other env
    other.sync()
    cal.sync()
    assert len(cal) == 5 == len(other)
    assert cal.refine() == pytest.approx(np.tile(goal_colour, 3), abs=1e-6)  # the exact match wins
    assert cal.match["pixel_distance"] == pytest.approx(0.0)


def test_thumbnails_blur_by_hand():
    from teachbot.perception.calibrate import BLUR, THUMB, blurred

    t = np.zeros((1, THUMB, THUMB, 3), np.uint8)
    t[0, THUMB // 2, THUMB // 2] = 255
    b = blurred(t).reshape(THUMB, THUMB, 3)
    g = np.exp(-0.5 / BLUR**2)  # one pixel off the centre, relative to the centre (separable Gaussian)
    assert b[THUMB // 2, THUMB // 2 + 1, 0] / b[THUMB // 2, THUMB // 2, 0] == pytest.approx(g, rel=0.05)
    assert b.sum() / 3 == pytest.approx(255.0, rel=1e-3)  # a blur keeps the total


def test_pose_points_are_the_kinematics_joint_3_joint_4_and_tool():
    from teachbot.perception.calibrate import pose_points
    from teachbot.robots.arm.kinematics import fk, fk_points

    q = np.array([0.3, -0.2, 0.4, 0.1])
    pts = pose_points(q)
    assert pts[6:9] == pytest.approx(fk(q)) and pts[:3] == pytest.approx(fk_points(q)[1])


def test_a_corrupt_or_foreign_calibration_file_is_named(tmp_path):
    bad = tmp_path / "cal.npz"
    bad.write_bytes(b"not an npz")
    cal = ToolGoalCalibration(FakeTrunk(), bad)
    cal.add(frame(np.array([0.1, 0.2, 0.3])), np.zeros(4))
    with pytest.raises(ValueError, match="cal.npz.*unreadable"):
        cal.sync()
    np.savez(
        bad,
        joints=np.zeros((2, 4)),
        pose=np.zeros((2, 4)),
        base=np.zeros((2, 4)),
        thumbs=np.zeros((2, 3, 3, 3), np.uint8),
    )
    with pytest.raises(ValueError, match="not written by this version"):
        cal.sync()


def test_nan_joint_readings_are_not_kept():
    cal = ToolGoalCalibration(FakeTrunk(), None)
    cal.add(frame(np.array([0.1, 0.2, 0.3])), np.array([np.nan, 0.0, 0.0, 0.0]))
    cal.sync()
    assert len(cal) == 0


def test_arm_reach_image_tool_space(tmp_path):
    """The achieved goal is fk(joint readings), the desired goal the image's estimate; the reward is
    minus their distance; frames accumulate in the file and the estimate is redone at each reset."""
    from teachbot.perception.calibrate import pose_points
    from teachbot.perception.model import EmbeddingConfig, build_model, save_model
    from teachbot.registry import make_env
    from teachbot.robots.arm.kinematics import fk

    model = save_model(
        tmp_path / "m.pt",
        build_model(EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False)),
    )
    path = tmp_path / "cal.npz"
    env = make_env(
        "arm-reach-image", model=str(model), goal_space="tool", calibration=str(path), reward="distance"
    )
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
        assert len(f["pose"]) == 13  # the first reset's frame and 12 steps
        tools = f["pose"][:, 6:9]
    cal = env.unwrapped.task.calibration
    assert cal.match["frames"] == 13  # re-estimated at the reset: a gated frame's tool, or the base's
    goal = env.unwrapped.task.goal
    if cal.match["gated"]:
        assert np.abs(tools - goal).max(axis=1).min() < 1e-6
    else:
        assert goal == pytest.approx(first)
    env.close()
    pose_env = make_env("arm-reach-image", model=str(model), goal_space="pose")
    obs, _ = pose_env.reset(seed=0)
    q = pose_env.unwrapped.robot.read().positions
    assert obs["achieved_goal"] == pytest.approx(pose_points(q), abs=1e-6) and obs["desired_goal"].shape == (
        9,
    )
    pose_env.close()
    with pytest.raises(ValueError, match="goal_space='tool' needs a perception model with base=arm"):
        make_env("arm-reach-image", goal_space="tool")
    with pytest.raises(ValueError, match="goal_space='joint'"):
        make_env("arm-reach-image", model=str(model), goal_space="joint")


def test_pose_space_rewards_the_tool_distance_alone(tmp_path):
    """goal_space="pose": the goals carry joints 3, 4 and the tool, the reward reads the tool alone --
    two poses with the tool at the same place (the arm is redundant) get the same reward, whatever
    their wrist; HER's vectorised compute_reward agrees with the step's reward."""
    from teachbot.perception.calibrate import pose_points
    from teachbot.perception.model import EmbeddingConfig, build_model, save_model
    from teachbot.registry import make_env
    from teachbot.robots.arm.kinematics import fk

    model = save_model(
        tmp_path / "m.pt",
        build_model(EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False)),
    )
    env = make_env("arm-reach-image", model=str(model), goal_space="pose", reward="distance")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, r, *_ = env.step(env.action_space.sample())
        tool = fk(env.unwrapped.robot.read().positions)
        assert r == pytest.approx(-np.linalg.norm(tool - obs["desired_goal"][6:9]), abs=1e-5)
        assert r == pytest.approx(float(env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"])))
    goal = pose_points(np.array([0.3, -0.2, 0.4, 0.5])).astype(np.float32)
    other = goal.copy()
    other[:6] += 0.05  # the same tool point, another posture
    far = goal.copy()
    far[6:9] += np.array([0.03, 0.0, -0.04], np.float32)  # 5 cm off at the tool
    r = env.unwrapped.compute_reward(np.stack([goal, other, far]), np.stack([goal, goal, goal]))
    np.testing.assert_allclose(r, [0.0, 0.0, -0.05], atol=1e-6)
    env.close()


@pytest.mark.parametrize("space", ["tool", "pose"])
def test_explore_looks_around_the_estimate_before_each_training_episode(tmp_path, space):
    from teachbot.perception.calibrate import pose_points
    from teachbot.perception.model import EmbeddingConfig, build_model, save_model
    from teachbot.registry import make_env
    from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

    model = save_model(
        tmp_path / "m.pt",
        build_model(EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False)),
    )
    env = make_env("arm-reach-image", model=str(model), goal_space=space, explore=0.05)
    task = env.unwrapped.task
    obs, _ = env.reset(seed=0)
    cal = task.calibration
    looks = len(cal) - 1  # the episode's first frame is the last one
    assert 4 <= looks <= task.LOOKS
    first = cal.pose[0].astype(float)  # the first look: the joints that fit the base's estimate
    assert np.linalg.norm(first[6:9] - cal.base_goal[6:9]) < 0.05
    assert obs["desired_goal"] == pytest.approx(task.estimate)  # the learner aims at the estimate
    env.step(env.action_space.sample())
    env.reset(seed=1)
    assert len(cal) >= 1 + looks + 1 + 4
    q = env.unwrapped.robot.read().positions
    assert np.all(q >= JOINT_LOW - 1e-9) and np.all(q <= JOINT_HIGH + 1e-9)
    assert obs["achieved_goal"].shape == ((3,) if space == "tool" else pose_points(q).shape)
    env.close()
    quiet = make_env("arm-reach-image", model=str(model), goal_space=space)  # evaluation: no looks
    quiet.reset(seed=0)
    assert len(quiet.unwrapped.task.calibration) == 1
    quiet.close()


def test_gauss_newton_step_lands_on_the_goal_of_a_linear_image(monkeypatch):
    """Frames whose colour is linear in the joints (colour = 0.3 + 0.5 q[:3]): one damped step from
    the best frame, with the Jacobian regressed from its neighbours, lands on the goal's joints
    (damping 1 % of the mean curvature and 8-bit colour: within 0.02 rad)."""
    import teachbot.perception.calibrate as calibrate

    monkeypatch.setattr(calibrate, "pose_points", lambda q: np.tile(np.asarray(q, float)[:3], 3))
    cal = ToolGoalCalibration(FakeTrunk(), None, gate=1.0)

    def colour(q):
        return 0.3 + 0.5 * np.asarray(q)[:3]

    q_goal = np.array([0.1, 0.2, 0.3, 0.0])
    cal.set_goal(frame(colour(q_goal)))
    rng = np.random.default_rng(0)
    q_best = q_goal + np.array([0.06, -0.05, 0.04, 0.0])
    cal.add(frame(colour(q_best)), q_best)
    for _ in range(12):
        q = q_best + rng.uniform(-0.1, 0.1, 4) * [1, 1, 1, 0] + np.array([0.04, 0.0, 0.0, 0.0])
        cal.add(frame(colour(q)), q)  # all a little farther from the goal than q_best, most of them
    cal.sync()
    cal.refine()
    assert cal.proposal is not None
    assert cal.proposal[:3] == pytest.approx(q_goal[:3], abs=0.02)
