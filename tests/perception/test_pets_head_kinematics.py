"""``pets-head`` with ``head_model=arm-kinematics``: the cost through the arm's exact forward
kinematics instead of a learned head (goal spaces computed from the joint readings)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from teachbot.agents.pets.latent_head import PETSHeadAgent, PETSHeadConfig
from teachbot.buffers import ReplayBuffer
from teachbot.perception.calibrate import pose_points
from teachbot.robots.arm.kinematics import fk, fk_points, fk_points_torch

SMALL = {
    "hidden": 16,
    "layers": 2,
    "population": 20,
    "elites": 4,
    "horizon": 4,
    "max_epochs": 3,
    "threads": 1,
}


def spaces(obs_dim: int, goal_dim: int) -> tuple[gym.spaces.Dict, gym.spaces.Box]:
    box = lambda n: gym.spaces.Box(-10.0, 10.0, (n,), np.float32)  # noqa: E731
    obs = gym.spaces.Dict(
        {"observation": box(obs_dim), "achieved_goal": box(goal_dim), "desired_goal": box(goal_dim)}
    )
    return obs, gym.spaces.Box(-1.0, 1.0, (4,), np.float32)


def test_torch_forward_kinematics_equals_numpy_and_its_gradient_matches_finite_differences():
    q = np.random.default_rng(0).uniform(-2.5, 2.5, (50, 4))
    qt = torch.tensor(q, dtype=torch.float64, requires_grad=True)
    points = fk_points_torch(qt)
    np.testing.assert_allclose(points.detach().numpy(), fk_points(q), atol=1e-12)
    # d(tool x)/dq by autograd vs central differences of the numpy FK
    points[:, 3, 0].sum().backward()
    eps = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = eps
        fd = (fk(q + dq)[:, 0] - fk(q - dq)[:, 0]) / (2 * eps)
        np.testing.assert_allclose(qt.grad[:, j].numpy(), fd, atol=1e-7)


@pytest.mark.parametrize("goal_dim", [9, 3])
def test_the_kinematic_cost_is_the_goal_space_distance(goal_dim):
    """The cost of a state is ||pose(q) - goal|| exactly (pose: joints 3, 4 and the tool; tool: 3)."""
    obs_space, act_space = spaces(8, goal_dim)
    agent = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**SMALL, head_model="arm-kinematics"))
    assert agent.head_in == 4
    rng = np.random.default_rng(1)
    q_goal = rng.uniform(-1, 1, 4)
    goal = pose_points(q_goal) if goal_dim == 9 else fk(q_goal)
    cost = agent._cost({"observation": np.zeros(8, np.float32), "desired_goal": goal.astype(np.float32)})
    q = rng.uniform(-1.5, 1.5, (64, 4))
    states = torch.as_tensor(np.c_[q, rng.normal(size=(64, 4))], dtype=torch.float32)
    with torch.no_grad():
        c = cost(states, torch.zeros(64, 4)).numpy()
    achieved = pose_points(q) if goal_dim == 9 else fk(q)
    np.testing.assert_allclose(c, np.linalg.norm(achieved - goal, axis=-1), atol=1e-5)
    with torch.no_grad():  # zero at the goal's joints
        at_goal = cost(
            torch.as_tensor(np.r_[q_goal, np.zeros(4)][None], dtype=torch.float32), torch.zeros(1, 4)
        )
    assert float(at_goal) < 1e-5


def test_no_head_is_fitted_and_the_state_round_trips():
    obs_space, act_space = spaces(8, 9)
    cfg = PETSHeadConfig(**SMALL, head_model="arm-kinematics")
    agent = PETSHeadAgent(obs_space, act_space, cfg, seed=3)
    rng = np.random.default_rng(2)
    buf = ReplayBuffer(500, obs_space, act_space)
    for i in range(100):
        q = rng.uniform(-1, 1, 4)
        a = rng.uniform(-1, 1, 4)
        o = {"observation": np.r_[q, np.zeros(4)].astype(np.float32),
             "achieved_goal": pose_points(q).astype(np.float32), "desired_goal": np.zeros(9, np.float32)}  # fmt: skip
        o2 = {**o, "observation": np.r_[q + 0.1 * a, a].astype(np.float32),
              "achieved_goal": pose_points(q + 0.1 * a).astype(np.float32)}  # fmt: skip
        buf.add(o, a.astype(np.float32), 0.0, o2, False, (i + 1) % 50 == 0)
    stats = agent.on_episode_end(buf)
    assert agent.trained and not agent.head_fitted and "head_mse" not in stats
    fresh = PETSHeadAgent(obs_space, act_space, cfg, seed=99)
    fresh.load_state_dict(agent.state_dict())
    obs = {"observation": np.full(8, 0.3, np.float32), "achieved_goal": np.zeros(9, np.float32),
           "desired_goal": pose_points(np.zeros(4)).astype(np.float32)}  # fmt: skip
    np.testing.assert_array_equal(agent.act(obs, explore=False), fresh.act(obs, explore=False))


@pytest.mark.parametrize(
    ("obs_dim", "goal_dim", "cfg", "why"),
    [
        (8, 16, {}, "goal space of the tool \\(3\\) or the pose \\(9\\), got 16"),
        (8, 9, {"head_inputs": 8}, "head_inputs 0 or 4, got 8"),
        (8, 9, {"head_model": "fk"}, "head_model"),
    ],
)
def test_bad_kinematic_settings_are_named(obs_dim, goal_dim, cfg, why):
    obs_space, act_space = spaces(obs_dim, goal_dim)
    with pytest.raises(ValueError, match=why):
        PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**{"head_model": "arm-kinematics", **cfg}))


@pytest.mark.parametrize("head_model", ["learned", "arm-kinematics"])
def test_yaw_cost_adds_the_base_facing_term_to_the_goal_cost(head_model):
    """yaw_cost w: cost = goal-space cost + w * rho_g * max(0, |q1 - phi_g| - 0.3), by hand: the goal's
    tool at (0, 0.2) m (rho_g 0.2, phi_g pi/2); q1 = pi/2 adds nothing, q1 = 0 adds
    w * 0.2 * (pi/2 - 0.3), q1 = -pi/2 w * 0.2 * (pi - 0.3)."""
    obs_space, act_space = spaces(8, 9)
    goal = np.r_[np.zeros(6), 0.0, 0.2, 0.15].astype(np.float32)
    obs = {"observation": np.zeros(8, np.float32), "desired_goal": goal}
    cfg = dict(SMALL, state_frame="arm_yaw", head_inputs=4, head_model=head_model)
    plain = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**cfg), seed=3)
    yawed = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**cfg, yaw_cost=2.0), seed=3)
    q1 = torch.tensor([np.pi / 2, 0.0, -np.pi / 2])
    states = torch.zeros(3, 8)
    states[:, 0] = q1
    states[:, 1:4] = torch.tensor([-0.5, 0.4, 0.3])
    with torch.no_grad():
        extra = yawed._cost(obs)(states, torch.zeros(3, 4)) - plain._cost(obs)(states, torch.zeros(3, 4))
    expect = 2.0 * 0.2 * np.array([0.0, np.pi / 2 - 0.3, np.pi - 0.3])
    np.testing.assert_allclose(extra.numpy(), expect, atol=1e-5)


def test_yaw_cost_needs_a_tool_or_pose_goal_space():
    obs_space, act_space = spaces(8, 16)  # an embedding: no tool position to take the azimuth of
    cfg = PETSHeadConfig(**SMALL, state_frame="arm_yaw", head_inputs=4, yaw_cost=1.0)
    with pytest.raises(
        ValueError, match=r"yaw_cost=1.0 needs the arm's goal space of the tool \(3\) or the pose"
    ):
        PETSHeadAgent(obs_space, act_space, cfg)
