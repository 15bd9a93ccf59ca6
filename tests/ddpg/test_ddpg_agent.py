"""DDPG: hand-computed targets, the update step, soft updates, normaliser, save/load, determinism."""

from __future__ import annotations

import copy
import io

import numpy as np
import pytest
import torch
from gymnasium import spaces

from teachbot.agents.base import build_agent
from teachbot.agents.ddpg import DDPGAgent, DDPGConfig, DDPGLosses, Normalizer, soft_update
from teachbot.agents.ddpg.agent import mlp
from teachbot.buffers import Batch
from teachbot.config import ConfigError

GOAL_OBS = spaces.Dict(
    {
        "observation": spaces.Box(-5, 5, (3,), np.float32),
        "achieved_goal": spaces.Box(-5, 5, (2,), np.float32),
        "desired_goal": spaces.Box(-5, 5, (2,), np.float32),
    }
)
ACT = spaces.Box(-2.0, 2.0, (2,), np.float32)


def _set(lin: torch.nn.Linear, w, b) -> None:
    with torch.no_grad():
        lin.weight.copy_(torch.tensor(w, dtype=torch.float32))
        lin.bias.copy_(torch.tensor(b, dtype=torch.float32))


def tiny_nets():
    actor = mlp(1, (1,), 1, torch.nn.Tanh())  # mu'(x) = tanh(relu(x))
    _set(actor[0], [[1.0]], [0.0])
    _set(actor[2], [[1.0]], [0.0])
    critic = mlp(2, (1,), 1)  # Q'(x, a) = relu(x + 2a) - 3
    _set(critic[0], [[1.0, 2.0]], [0.0])
    _set(critic[2], [[1.0]], [-3.0])
    return actor, critic


def test_critic_target_matches_hand_computation():
    actor, critic = tiny_nets()
    x2 = torch.tensor([[0.5], [5.0], [0.5]])
    r = torch.tensor([-1.0, 0.0, -1.0])
    done = torch.tensor([0.0, 0.0, 1.0])
    y = DDPGLosses.target(critic, actor, r, x2, done, 0.98, None)
    q1 = 0.5 + 2 * np.tanh(0.5) - 3  # -1.575766
    q2 = 5.0 + 2 * np.tanh(5.0) - 3  # 3.999818
    np.testing.assert_allclose(y.numpy(), [-1 + 0.98 * q1, 0.98 * q2, -1.0], rtol=1e-6)
    yc = DDPGLosses.target(critic, actor, r, x2, done, 0.98, (-50.0, 0.0))
    np.testing.assert_allclose(yc.numpy(), [-1 + 0.98 * q1, 0.0, -1.0], rtol=1e-6)  # positive target clipped
    _set(critic[2], [[1.0]], [-100.0])
    yl = DDPGLosses.target(critic, actor, r, x2, done, 0.98, (-50.0, 0.0))
    assert float(yl[0]) == -50.0  # -1 + 0.98 * (-98.6...) < -1/(1-0.98)


def test_actor_loss_includes_action_penalty():
    actor, critic = tiny_nets()
    x = torch.tensor([[0.5], [1.0]])
    pi = np.tanh([0.5, 1.0])
    q = np.maximum(np.array([0.5, 1.0]) + 2 * pi, 0) - 3
    expect = -q.mean() + 1.0 * np.mean(pi**2)
    np.testing.assert_allclose(DDPGLosses.actor(actor, critic, x, 1.0).item(), expect, rtol=1e-6)


def test_soft_update_formula():
    t = [torch.tensor([0.0, 10.0]), torch.tensor([[1.0]])]
    s = [torch.tensor([1.0, 0.0]), torch.tensor([[3.0]])]
    soft_update(t, s, 0.05)
    np.testing.assert_allclose(t[0].numpy(), [0.05, 9.5])
    np.testing.assert_allclose(t[1].numpy(), [[1.1]])


def make_batch(rng: np.random.Generator, n: int = 32) -> Batch:
    def obs():
        return {
            "observation": rng.normal(size=(n, 3)).astype(np.float32),
            "achieved_goal": rng.normal(size=(n, 2)).astype(np.float32),
            "desired_goal": rng.normal(size=(n, 2)).astype(np.float32),
        }

    return Batch(
        obs(),
        rng.uniform(-2, 2, (n, 2)).astype(np.float32),
        -rng.integers(0, 2, n).astype(np.float32),
        obs(),
        np.zeros(n, np.float32),
    )


def test_update_step_uses_pre_update_critic_and_adam_first_step():
    """Adam's first step moves every weight by lr * g / (|g| + eps); g of the critic comes from the
    critic loss only, g of the actor from the actor loss through the *pre-update* critic."""
    cfg = DDPGConfig(hidden=(8, 8))
    ag = DDPGAgent(GOAL_OBS, ACT, cfg, seed=3)
    batch = make_batch(np.random.default_rng(0))
    ag.update_normalizers(batch.obs)
    actor0, critic0 = copy.deepcopy(ag.actor), copy.deepcopy(ag.critic)
    actor_t0, critic_t0 = copy.deepcopy(ag.actor_t), copy.deepcopy(ag.critic_t)
    x, x2 = ag.preprocess(batch.obs), ag.preprocess(batch.next_obs)
    a = torch.from_numpy(batch.action / 2.0)  # action box [-2, 2] -> [-1, 1]
    y = DDPGLosses.target(
        critic_t0, actor_t0, torch.from_numpy(batch.reward), x2, torch.zeros(32), 0.98, (-50.0, 0.0)
    )
    gc = torch.autograd.grad(DDPGLosses.critic(critic0, x, a, y)[0], list(critic0.parameters()))
    ga = torch.autograd.grad(DDPGLosses.actor(actor0, critic0, x, 1.0), list(actor0.parameters()))
    ag.update(batch)
    for p0, g, p1 in zip(critic0.parameters(), gc, ag.critic.parameters()):
        torch.testing.assert_close(p1.detach(), p0.detach() - 9e-4 * g / (g.abs() + 1e-8), rtol=0, atol=1e-6)
    for p0, g, p1 in zip(actor0.parameters(), ga, ag.actor.parameters()):
        torch.testing.assert_close(p1.detach(), p0.detach() - 9e-4 * g / (g.abs() + 1e-8), rtol=0, atol=1e-6)
    for pt0, p1, pt1 in zip(critic_t0.parameters(), ag.critic.parameters(), ag.critic_t.parameters()):
        torch.testing.assert_close(pt1, 0.95 * pt0 + 0.05 * p1.detach(), rtol=0, atol=1e-7)


def test_normalizer_known_values_and_chunking():
    n = Normalizer(1, clip=5.0, eps=0.01)
    n.update(np.array([[0.0], [2.0], [4.0]]))
    std = np.sqrt(8 / 3)
    np.testing.assert_allclose(
        n(torch.tensor([[6.0], [100.0], [2.0]])).numpy()[:, 0], [4 / std, 5.0, 0.0], rtol=1e-6
    )
    np.testing.assert_allclose(n.numpy(np.array([6.0])), [4 / std], rtol=1e-6)
    m = Normalizer(1)
    for v in (0.0, 2.0, 4.0):
        m.update(np.array([[v]]))
    np.testing.assert_allclose(m.std.numpy(), n.std.numpy(), rtol=1e-7)
    c = Normalizer(2, eps=0.01)
    c.update(np.ones((10, 2)) * 3.0)
    np.testing.assert_allclose(c.std.numpy(), [0.01, 0.01], rtol=1e-6)  # std floored at eps
    big = Normalizer(1, clip_obs=200.0)
    big.update(np.array([[1e6], [-1e6]]))
    np.testing.assert_allclose(big.std.numpy(), [200.0], rtol=1e-6)  # raw values clipped to +-200 first


def test_exploration_noise_and_random_actions_are_in_bounds_and_scaled():
    ag = DDPGAgent(GOAL_OBS, ACT, DDPGConfig(hidden=(8,), noise_eps=0.0, random_eps=1.0), seed=0)
    obs = {k: np.zeros(s.shape, np.float32) for k, s in GOAL_OBS.spaces.items()}
    acts = np.array([ag.act(obs, explore=True) for _ in range(400)])
    assert acts.min() < -1.8 and acts.max() > 1.8 and np.all(np.abs(acts) <= 2.0)  # uniform on [-2, 2]
    greedy = DDPGAgent(GOAL_OBS, ACT, DDPGConfig(hidden=(8,), noise_eps=0.2, random_eps=0.0), seed=0)
    a0 = greedy.act(obs, explore=False)
    noisy = np.array([greedy.act(obs, explore=True) for _ in range(2000)])
    # noise std 0.2 of the half-range 2.0 -> 0.4 in env units (clipping at the box barely matters here)
    np.testing.assert_allclose(noisy.std(0), 0.4, rtol=0.1)
    np.testing.assert_allclose(noisy.mean(0), a0, atol=0.05)


def test_state_dict_round_trip_weights_only():
    ag = build_agent("ddpg", GOAL_OBS, ACT, {"hidden": "(16, 16)"}, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        ag.update(make_batch(rng))
    buf = io.BytesIO()
    torch.save(ag.state_dict(), buf)
    buf.seek(0)
    other = build_agent("ddpg", GOAL_OBS, ACT, {"hidden": "(16, 16)"}, seed=99)
    other.load_state_dict(torch.load(buf, weights_only=True))
    obs = {k: rng.normal(size=s.shape).astype(np.float32) for k, s in GOAL_OBS.spaces.items()}
    for explore in (False, True, True):
        np.testing.assert_array_equal(ag.act(obs, explore), other.act(obs, explore))
    b = make_batch(rng)
    assert ag.update(b) == other.update(b)  # optimiser state and normaliser restored too


def test_flat_box_observations():
    ag = DDPGAgent(
        spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (1,), np.float32), DDPGConfig(hidden=(8,))
    )
    a = ag.act(np.zeros(3, np.float32), explore=False)
    assert a.shape == (1,) and np.isfinite(a).all()
    rng = np.random.default_rng(0)
    b = Batch(
        rng.normal(size=(16, 3)).astype(np.float32),
        rng.uniform(-1, 1, (16, 1)).astype(np.float32),
        np.zeros(16, np.float32),
        rng.normal(size=(16, 3)).astype(np.float32),
        np.zeros(16, np.float32),
    )
    assert np.isfinite(ag.update(b)["critic_loss"])


def test_bad_config_and_spaces():
    with pytest.raises(ConfigError, match="gamma"):
        build_agent("ddpg", GOAL_OBS, ACT, {"gamma": "1.5"})
    with pytest.raises(TypeError, match="Box action"):
        DDPGAgent(GOAL_OBS, spaces.Discrete(3))


def test_device_config_and_checkpoint_loads_on_cpu(tmp_path, monkeypatch):
    """device=auto|cpu|cuda: a bad value is a ConfigError naming it; 'cuda' without a GPU is a clear
    error; a checkpoint written from one device loads with map_location cpu (weights only)."""
    from teachbot.devices import DeviceError, load_checkpoint, resolve_device

    with pytest.raises(ConfigError, match="device='tpu'"):
        build_agent("ddpg", GOAL_OBS, ACT, {"device": "tpu"})
    monkeypatch.setenv("TEACHBOT_DEVICE", "cpu")
    assert resolve_device("auto") == torch.device("cpu")  # what CI pins
    if not torch.cuda.is_available():
        with pytest.raises(DeviceError, match="no CUDA"):
            resolve_device("cuda")
    dev = "cuda" if torch.cuda.is_available() else "cpu"  # on a GPU machine: written from the GPU
    ag = build_agent("ddpg", GOAL_OBS, ACT, {"hidden": "(16, 16)", "device": dev}, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        ag.update(make_batch(rng))
    torch.save(ag.state_dict(), tmp_path / "ck.pt")
    state = load_checkpoint(tmp_path / "ck.pt", "cpu")
    assert all(t.device.type == "cpu" for t in state["actor"].values())
    other = build_agent("ddpg", GOAL_OBS, ACT, {"hidden": "(16, 16)", "device": "cpu"}, seed=5)
    other.load_state_dict(state)
    obs = {k: rng.normal(size=s.shape).astype(np.float32) for k, s in GOAL_OBS.spaces.items()}
    np.testing.assert_allclose(ag.act(obs, False), other.act(obs, False), rtol=1e-5, atol=1e-6)


def test_loads_a_checkpoint_of_the_torch_optim_agent():
    """Checkpoints written before the fused update (torch.optim.Adam state dicts) still load."""
    ag = build_agent("ddpg", GOAL_OBS, ACT, {"hidden": "(8,)"}, seed=0)
    st = ag.state_dict()
    for name, net in (("actor_opt", ag.actor), ("critic_opt", ag.critic)):
        ps = list(net.parameters())
        st[name] = {
            "state": {
                i: {
                    "step": torch.tensor(7.0),
                    "exp_avg": torch.full_like(p, 0.5),
                    "exp_avg_sq": torch.ones_like(p),
                }
                for i, p in enumerate(ps)
            },
            "param_groups": [{"params": list(range(len(ps)))}],
        }
    ag.load_state_dict(st)
    new = ag.state_dict()["actor_opt"]
    assert new["step"] == 7.0 and all(torch.all(m == 0.5) for m in new["exp_avg"])
