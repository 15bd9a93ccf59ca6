"""``device`` for the IDK Q-learner (issue 17): the spec check, CUDA refused without one, and the torch
backend a CUDA device trains (checked here on the CPU against the numpy network it replaces)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.idk_dqn import agent as idk_agent
from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
from teachbot.agents.idk_dqn.network import NumpyQ, TorchQ
from teachbot.buffers import Batch
from teachbot.config import ConfigError
from teachbot.envs.grasp_grid import GraspGridEnv
from teachbot.io import atomic_save_torch, load_torch


def test_device_field_is_checked_and_cuda_without_a_gpu_is_refused(monkeypatch):
    assert IdkDQNConfig().device == "cpu"
    with pytest.raises(ConfigError, match="device.*'gpu'"):
        IdkDQNConfig(device="gpu")
    env = GraspGridEnv(10)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="device='cuda'.*no CUDA"):
        build_agent("idk-dqn", env.observation_space, env.action_space, {"device": "cuda"})
    for name in ("idk-dqn", "egreedy-dqn"):  # auto without a GPU: the numpy network, as before
        ag = build_agent(name, env.observation_space, env.action_space, {"device": "auto"})
        assert isinstance(ag.q, NumpyQ) and ag.device.type == "cpu"


def test_a_non_cpu_device_gets_the_torch_network(monkeypatch):
    """The wiring a CUDA device takes (a meta device stands in: no data, only placement)."""
    env = GraspGridEnv(10)
    monkeypatch.setattr(idk_agent, "resolve_device", lambda spec: torch.device("meta"))
    ag = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(idk_bias=0.5), seed=3)
    assert isinstance(ag.q, TorchQ) and ag.device.type == "meta"
    assert all(p.device.type == "meta" for p in ag.q.net.parameters())


def _batch(rng: np.random.Generator, action: int | None = None) -> Batch:
    return Batch(
        obs=(rng.random((1, 100)) < 0.3).astype(np.float32),
        action=np.array([rng.integers(0, 8) if action is None else action]),
        reward=np.array([rng.choice([-1.0, 1.0])], np.float32),
        next_obs=(rng.random((1, 100)) < 0.3).astype(np.float32),
        terminated=np.array([rng.random() < 0.1], np.float32),
    )


@pytest.mark.parametrize("mode", ["idk", "egreedy"])
def test_torch_backend_trains_like_the_numpy_network(mode):
    """50 agent steps (act, store, SGD on 30) with TorchQ on the CPU vs NumpyQ: same Q values within
    float rounding, same decisions, same replay."""
    env = GraspGridEnv(10)
    cfg = IdkDQNConfig(mode=mode, idk_bias=0.3, td_clip=1.0)
    a = IdkDQN(env.observation_space, env.action_space, cfg, seed=1)
    b = IdkDQN(env.observation_space, env.action_space, cfg, seed=1)
    assert isinstance(b.q, NumpyQ)
    b.q = TorchQ(b.q, torch.device("cpu"))
    for w1, w2 in zip(a.q.W + a.q.b, b.q.W + b.q.b):
        np.testing.assert_array_equal(w1, w2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        batch = _batch(rng)
        act = int(a.act(batch.obs[0], True))
        assert act == int(b.act(batch.obs[0], True))
        batch = batch._replace(action=np.array([act]))  # the executed decision, as the Trainer stores
        la, lb = a.update(batch), b.update(batch)
        assert la.keys() == lb.keys()
        if la:
            assert la["loss"] == pytest.approx(lb["loss"], rel=1e-4, abs=1e-7)
    x = (rng.random((20, 100)) < 0.3).astype(np.float32)
    np.testing.assert_allclose(a.q.forward(x), b.q.forward(x), atol=1e-5)
    assert a.r_size == b.r_size and np.array_equal(a.r_act, b.r_act)


def test_checkpoints_cross_between_the_torch_and_numpy_networks(tmp_path):
    """A TorchQ agent's checkpoint holds CPU tensors, loads weights-only into a numpy agent and back."""
    env = GraspGridEnv(10)
    t = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(), seed=2)
    t.q = TorchQ(t.q, torch.device("cpu"))
    rng = np.random.default_rng(4)
    for _ in range(40):
        t.update(_batch(rng))
    state = t.state_dict()
    assert all(v.device.type == "cpu" for v in state["q"].values())
    path = atomic_save_torch(tmp_path / "ck.pt", state)
    n = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(), seed=9)
    n.load_state_dict(load_torch(path))
    x = (rng.random((5, 100)) < 0.3).astype(np.float32)
    np.testing.assert_allclose(n.q.forward(x), t.q.forward(x), atol=1e-6)
    t2 = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(), seed=9)
    t2.q = TorchQ(t2.q, torch.device("cpu"))
    t2.load_state_dict(load_torch(atomic_save_torch(tmp_path / "ck2.pt", n.state_dict())))
    np.testing.assert_allclose(t2.q.forward(x), n.q.forward(x), atol=1e-6)
    small = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(hidden=40), seed=0)
    small.q = TorchQ(small.q, torch.device("cpu"))
    bad = {k: v[:, :-1] if k == "l2.weight" else v for k, v in state["q"].items()}
    with pytest.raises(ValueError, match="layer 2"):
        small.q.load_torch_state(bad)
