"""``device`` for qlambda / ebnn (issue 17): the spec check, CUDA refused without one, checkpoints on the
CPU, and every tensor the maths creates on its inputs' device (a meta device stands in for CUDA)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.ebnn import agent as ebnn_agent
from teachbot.agents.ebnn import core
from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig, QLambdaAgent, QLambdaConfig
from teachbot.agents.ebnn.models import ActionModels
from teachbot.agents.ebnn.nets import PerActionMLP
from teachbot.config import ConfigError
from teachbot.envs.nav.marker import NavMarkerEnv

torch.set_num_threads(1)  # tiny nets; threads only contend on the shared 2-core machine
META = torch.device("meta")


def test_device_field_is_checked_and_cuda_without_a_gpu_is_refused(monkeypatch):
    assert QLambdaConfig().device == "cpu" and EBNNConfig().device == "cpu"
    with pytest.raises(ConfigError, match="device.*'cuda:x'"):
        EBNNConfig(device="cuda:x")
    env = NavMarkerEnv()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="device='cuda:1'.*no CUDA"):
        build_agent("qlambda", env.observation_space, env.action_space, {"device": "cuda:1"})
    ag = build_agent("qlambda", env.observation_space, env.action_space, {"device": "auto"})
    assert ag.device.type == "cpu" and all(p.device.type == "cpu" for p in ag.q.parameters())


def _models(n_actions: int, d: int) -> ActionModels:
    net = PerActionMLP(n_actions, d, 5, d + 1, torch.Generator().manual_seed(0))
    for p in net.parameters():
        p.requires_grad_(False)
    return ActionModels(net, 0.1)


def test_agent_puts_nets_episodes_and_a_copy_of_the_models_on_its_device(monkeypatch):
    env = NavMarkerEnv()
    D, A = env.observation_space.shape[0], env.action_space.n
    monkeypatch.setattr(ebnn_agent, "resolve_device", lambda spec: META)
    cpu_models = _models(A, D)
    ag = EBNNAgent(env.observation_space, env.action_space, EBNNConfig(), seed=0, models=cpu_models)
    assert all(p.device == META for p in ag.q.parameters())
    assert next(ag.models.net.parameters()).device == META  # type: ignore[union-attr]
    assert next(cpu_models.net.parameters()).device.type == "cpu"  # the caller's models stay put
    monkeypatch.setattr(ag, "replay", lambda: {})  # meta tensors hold no values to fit
    rng = np.random.default_rng(0)
    for T in (4, 6):
        ag.add_episode(
            rng.random((T, D), dtype=np.float32),
            rng.integers(0, A, T),
            np.r_[np.zeros(T - 1), 100.0].astype(np.float32),
            rng.random((T, D), dtype=np.float32),
            True,
        )
    assert all(v.device == META for e in ag.episodes for v in e.values())
    assert all(v.device == META for v in ag._padded().values())


def test_the_maths_creates_its_tensors_on_the_inputs_device():
    E, T, D, A = 2, 3, 4, 3
    reward = torch.zeros(E, T, device=META)
    length = torch.tensor([3, 2], device=META)
    mask = torch.arange(T, device=META)[None] < length[:, None]
    term = torch.tensor([True, False], device=META)
    y = core.lambda_targets(reward, reward, mask, length, term, 0.9, 0.7)
    alpha = core.lob_weights(reward, mask, length, 0.5)
    q = PerActionMLP(A, D, 5, 1, torch.Generator().manual_seed(0)).to(META)
    m = PerActionMLP(A, D, 5, D + 1, torch.Generator().manual_seed(1)).to(META)
    s = torch.zeros(E * T, D, device=META)
    a = torch.zeros(E * T, dtype=torch.long, device=META)
    jac, gr = core.model_jacobians(m, s, a)
    g = core.ebnn_slopes(
        q, s.view(E, T, D), jac.view(E, T, D, D), gr.view(E, T, D), mask, length, term, 0.9, 0.7
    )
    assert {t.device for t in (y, alpha, jac, gr, g)} == {META}


@pytest.mark.parametrize(
    "cls,cfg", [(QLambdaAgent, QLambdaConfig(fit_steps=2)), (EBNNAgent, EBNNConfig(fit_steps=2))]
)
def test_checkpoint_tensors_are_cpu_copies(cls, cfg):
    env = NavMarkerEnv()
    D, A = env.observation_space.shape[0], env.action_space.n
    ag = cls(env.observation_space, env.action_space, cfg, seed=0, models=_models(A, D))
    rng = np.random.default_rng(1)
    ag.add_episode(
        rng.random((5, D), dtype=np.float32),
        rng.integers(0, A, 5),
        np.zeros(5, np.float32),
        rng.random((5, D), dtype=np.float32),
        False,
    )
    st = ag.state_dict()
    flat = [*st["q"].values(), *(v for e in st["episodes"] for v in e.values())]
    flat += [v for s in st["opt"]["state"].values() for v in s.values() if isinstance(v, torch.Tensor)]
    if "models" in st:
        flat += list(st["models"]["weights"].values())
    assert flat and all(t.device.type == "cpu" for t in flat)
    assert st["q"]["w1"].data_ptr() != ag.q.w1.data_ptr()  # a copy, not the live weights
