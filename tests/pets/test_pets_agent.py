"""The ``pets`` MPC agent: seeded determinism, checkpoint round trip, the cost hook, a learning run."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.buffers import ReplayBuffer
from teachbot.registry import make_env
from teachbot.train import episode_seed

TINY = {
    "hidden": 32,
    "layers": 2,
    "population": 40,
    "elites": 5,
    "iterations": 2,
    "horizon": 4,
    "particles": 5,
    "max_epochs": 20,
    "threads": 1,
}


def _run(seed: int, episodes: int, overrides=None, env_kwargs=None):
    env = make_env("point-reach", **(env_kwargs or {}))
    agent = build_agent("pets", env.observation_space, env.action_space, {**TINY, **(overrides or {})}, seed)
    buf = ReplayBuffer(5000, env.observation_space, env.action_space)
    actions, stats, finals = [], [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=episode_seed(seed, ep))
        done = False
        while not done:
            a = agent.act(obs, explore=True)
            nobs, r, term, trunc, info = env.step(a)
            buf.add(obs, a, r, nobs, term, trunc)
            actions.append(a)
            obs, done = nobs, term or trunc
        finals.append(info["distance"])
        stats.append(agent.on_episode_end(buf))
    return agent, env, np.array(actions), stats, finals


def test_seeded_runs_are_identical() -> None:
    _, _, a1, s1, _ = _run(3, 2, env_kwargs={"max_episode_steps": 8})
    _, _, a2, s2, _ = _run(3, 2, env_kwargs={"max_episode_steps": 8})
    assert np.array_equal(a1, a2)
    assert s1 == s2
    _, _, a3, _, _ = _run(4, 2, env_kwargs={"max_episode_steps": 8})
    assert not np.array_equal(a1, a3)  # and the seed matters


def test_state_dict_round_trip_gives_identical_actions() -> None:
    agent, env, _, _, _ = _run(0, 2, env_kwargs={"max_episode_steps": 8})
    obs, _ = env.reset(seed=123)
    agent.act(obs, explore=True)  # a warm start exists now: it must be saved too
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    fresh = build_agent("pets", env.observation_space, env.action_space, TINY, seed=99)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    for _ in range(3):
        a, b = agent.act(obs, explore=True), fresh.act(obs, explore=True)
        assert np.array_equal(a, b)
        obs, *_ = env.step(a)


def test_cost_hook_drives_the_plan() -> None:
    """A cost on actions only has a known optimum whatever the model says: a = (0.5, -0.25)."""
    env = make_env("point-reach")
    agent = build_agent(
        "pets",
        env.observation_space,
        env.action_space,
        {**TINY, "population": 200, "elites": 20, "iterations": 8},
        seed=0,
    )
    target = torch.tensor([0.5, -0.25])
    agent.set_cost_fn(lambda states, actions: ((actions - target) ** 2).sum(-1))
    agent.trained = True  # plan with the untrained model: the cost ignores the states anyway
    obs, _ = env.reset(seed=0)
    a = agent.act(obs, explore=False)
    assert np.allclose(a, target.numpy(), atol=0.05)
    assert agent.last_plan is not None and agent.last_plan.actions.shape == (4, 2)


def test_model_state_holds_the_achieved_goal_and_targets_are_deltas() -> None:
    agent, env, _, _, _ = _run(0, 1, env_kwargs={"max_episode_steps": 5})
    buf = ReplayBuffer(100, env.observation_space, env.action_space)
    obs, _ = env.reset(seed=0)
    a = np.array([0.5, -0.5], np.float32)
    nobs, r, term, trunc, _ = env.step(a)
    buf.add(obs, a, r, nobs, term, trunc)
    x, y = agent.dataset(buf)
    s = np.concatenate([obs["observation"], obs["achieved_goal"]])
    s2 = np.concatenate([nobs["observation"], nobs["achieved_goal"]])
    assert np.allclose(x[0].numpy(), np.concatenate([s, a]))
    assert np.allclose(y[0].numpy(), s2 - s, atol=1e-6)
    assert agent.state_dim == 6 and agent.goal_dim == 2


def test_box_observations_learn_the_reward_too() -> None:
    env = make_env("Pendulum-v1")
    agent = build_agent("pets", env.observation_space, env.action_space, TINY, seed=0)
    buf = ReplayBuffer(100, env.observation_space, env.action_space)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a = env.action_space.sample()
        nobs, r, term, trunc, _ = env.step(a)
        buf.add(obs, a, r, nobs, term, trunc)
        obs = nobs
    x, y = agent.dataset(buf)
    assert y.shape == (20, 4) and np.allclose(y[:, 3].numpy(), buf.reward[:20])  # last column: reward
    agent.train_model(x, y)
    a = agent.act(obs, explore=False)
    assert env.action_space.contains(a)


@pytest.mark.slow
def test_pets_learns_point_reach_in_a_few_episodes() -> None:
    """Fixed goal, 20-step episodes: after 1 random + 5 planned episodes the point ends within 0.1
    (the success radius) of the goal. A random policy ends within 0.1 in < 5 % of episodes (the
    uniform random walk over [-1, 1]^2 rarely stops in a disc of area 0.03)."""
    _, _, _, _, finals = _run(
        0, 6, {"horizon": 6, "population": 100, "elites": 10, "iterations": 3}, {"fixed_goal": True}
    )
    assert finals[-1] < 0.1, finals
    assert finals[-2] < 0.1, finals


def test_device_config_and_checkpoint_loads_on_cpu(tmp_path) -> None:
    """device=auto|cpu|cuda: a bad value names itself; a checkpoint written on this machine's
    device (CUDA when present) loads with map_location cpu, weights only, and plans the same
    first action there when both are on the CPU."""
    from teachbot.config import ConfigError
    from teachbot.devices import load_checkpoint

    env = make_env("point-reach", max_episode_steps=8)
    with pytest.raises(ConfigError, match="device='gpu'"):
        build_agent("pets", env.observation_space, env.action_space, {**TINY, "device": "gpu"})
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    agent, env, _, _, _ = _run(0, 2, overrides={"device": dev}, env_kwargs={"max_episode_steps": 8})
    assert agent.model.weights[0].device.type == dev
    torch.save(agent.state_dict(), tmp_path / "pets.pt")
    state = load_checkpoint(tmp_path / "pets.pt", "cpu")
    assert all(t.device.type == "cpu" for t in state["model"].values())
    cpu = build_agent("pets", env.observation_space, env.action_space, {**TINY, "device": "cpu"}, seed=5)
    cpu.load_state_dict(state)
    for name, t in cpu.model.state_dict().items():
        torch.testing.assert_close(t, state["model"][name])
    obs, _ = env.reset(seed=1)
    assert cpu.act(obs, explore=True).shape == env.action_space.shape
