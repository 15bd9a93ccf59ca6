"""Model-state frames (agents/pets/frames.py): the arm's joint-1 frame and its invariance."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.pets import frames
from teachbot.buffers import ReplayBuffer
from teachbot.registry import make_env

TINY = {
    "hidden": 16,
    "layers": 2,
    "population": 20,
    "elites": 4,
    "iterations": 2,
    "horizon": 3,
    "max_epochs": 5,
}


def test_arm_yaw_round_trip_and_known_values() -> None:
    rng = np.random.default_rng(0)
    o, g = rng.uniform(-3, 3, (6, 8)), rng.uniform(-0.3, 0.3, (6, 3))
    s = frames.encode("arm_yaw", o, g)
    assert s.shape == (6, 11)
    back = frames.decode_goal("arm_yaw", torch.as_tensor(s, dtype=torch.float64), 3).numpy()
    assert np.allclose(back, g, atol=1e-6)
    # hand-computed: q1 = 90 deg, tool (0, 0.2, 0.1) -> rho 0.2, lateral 0, z 0.1
    one = frames.encode("arm_yaw", np.array([np.pi / 2, 0, 0, 0, 0, 0, 0, 0]), np.array([0.0, 0.2, 0.1]))
    assert np.allclose(one[8:], [0.2, 0.0, 0.1], atol=1e-6)
    assert frames.dropped_inputs("arm_yaw") == (0,) and frames.dropped_inputs("raw") == ()


def _trained_arm_agent():
    env = make_env("arm-reach", goal_mode="sphere", max_episode_steps=20)
    agent = build_agent(
        "pets", env.observation_space, env.action_space, {**TINY, "state_frame": "arm_yaw"}, 3
    )
    buf = ReplayBuffer(1000, env.observation_space, env.action_space)
    rng = np.random.default_rng(3)
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        nobs, r, term, trunc, _ = env.step(a)
        buf.add(obs, a, r, nobs, term, trunc)
        obs = nobs
    agent.on_episode_end(buf)
    return agent, buf, obs


def test_arm_yaw_q1_is_not_an_input_and_plans_turn_with_the_base() -> None:
    agent, buf, obs = _trained_arm_agent()
    x, _ = agent.dataset(buf)
    assert torch.all(x[:, 0] == 0)  # the q1 column is constant in training
    assert torch.all(agent._folded.weights[0][:, 0, :] == 0)  # and has no weight when planning
    # the same state turned by d about the base (q1 + d, tool and goal rotated by d): every
    # candidate's predicted cost must be the same (same random draws), as the arm's physics are
    d = 0.7
    c, s = np.cos(d), np.sin(d)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = {k: np.asarray(v, np.float64).copy() for k, v in obs.items()}
    turned["observation"][0] += d
    turned["achieved_goal"] = rot @ turned["achieved_goal"]
    turned["desired_goal"] = rot @ turned["desired_goal"]
    acts = torch.rand(16, 3, 4, generator=torch.Generator().manual_seed(0)) * 2 - 1
    costs = []
    for o in (obs, turned):
        agent.gen.manual_seed(5)
        s0 = torch.as_tensor(agent.state_of(o).reshape(-1))
        costs.append(agent.evaluator(o)(s0, acts))
    assert torch.allclose(costs[0], costs[1], atol=1e-4)
    assert costs[0].std() > 1e-3  # and the costs do tell the candidates apart


def test_bad_frames_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="state_frame"):
        build_agent("pets", *_spaces("Pendulum-v1"), {"state_frame": "arm_yaw"}, 0)
    with pytest.raises(ValueError, match="arm_yaw.*8-d"):
        build_agent("pets", *_spaces("point-reach"), {"state_frame": "arm_yaw"}, 0)
    with pytest.raises(ValueError, match="state_frame"):
        build_agent("pets", *_spaces("point-reach"), {"state_frame": "polar"}, 0)


def _spaces(name: str):
    env = make_env(name)
    return env.observation_space, env.action_space
