"""The ``hitl`` agent: registry build, weights-only round trip, the trainer path, and a small
learning comparison (pre-trained vs scratch)."""

from __future__ import annotations

import io

import numpy as np
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.hitl.agent import HitlAgent, HitlConfig, LatestSampler, pretrain_from_config
from teachbot.buffers import ReplayBuffer
from teachbot.config import override
from teachbot.envs.arena import make_arena
from teachbot.experiments.hitl import run_robot


def test_state_dict_round_trip_weights_only():
    env = make_arena()
    ag = build_agent("hitl", env.observation_space, env.action_space, {"pretrain_epochs": "20"}, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):  # learn a little so the momentum buffers are non-trivial
        a = ag.act(obs, explore=True)
        nobs, *_ = env.step(a)
        ag.learn(obs[None], np.asarray(a)[None], nobs[None])
        obs = nobs
    buf = io.BytesIO()
    torch.save(ag.state_dict(), buf)
    buf.seek(0)
    fresh = build_agent("hitl", env.observation_space, env.action_space, {"pretrain": "false"}, seed=5)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    for _ in range(10):
        np.testing.assert_array_equal(ag.outputs(obs), fresh.outputs(obs))
        a = ag.act(obs, explore=False)
        nobs, *_ = env.step(a)
        la = ag.learn(obs[None], np.asarray(a)[None], nobs[None])
        lb = fresh.learn(obs[None], np.asarray(a)[None], nobs[None])
        assert la == lb  # same optimiser state too: identical updates
        obs = nobs


def test_latest_sampler_gives_the_newest_transition():
    env = make_arena()
    buf = ReplayBuffer(4, env.observation_space, env.action_space)
    obs, _ = env.reset(seed=0)
    for i in range(6):  # wraps the ring
        nobs, r, *_ = env.step(i % 4)
        buf.add(obs, i % 4, r, nobs, False, False)
        obs = nobs
    b = LatestSampler().sample(buf, 256, np.random.default_rng(0))
    assert b.action.shape == (1,) and int(b.action[0]) == 5 % 4
    np.testing.assert_array_equal(b.next_obs[0], obs)


def test_trainer_runs_online_learning_each_step(tmp_path):
    from teachbot.train import Trainer

    t = Trainer(
        "arena",
        "hitl",
        tmp_path / "run",
        {
            "steps": 100,
            "learning_starts": 0,
            "eval_every": 0,
            "eval_episodes": 1,
            "progress": False,
            "agent.pretrain_epochs": 30,
        },
    )
    t.train()
    assert t.updates == 100  # one update per step (Algorithm 3)
    rows = (tmp_path / "run" / "episodes.csv").read_text().splitlines()
    assert "loss" in rows[0] and len(rows) == 3  # 2 episodes of 50 steps


def test_continuous_agent_outputs_sigmoid_half_slope():
    env = make_arena(continuous=True)
    ag = HitlAgent(env.observation_space, env.action_space, HitlConfig(pretrain=False, output_k=0.5), seed=0)
    obs, _ = env.reset(seed=0)
    a = ag.act(obs, explore=False)
    assert a.shape == (4,) and np.all((a > 0) & (a < 1))
    with torch.no_grad():
        z = ag.net.fc2(torch.sigmoid(ag.net.fc1(torch.as_tensor(obs / 50.0))))
    np.testing.assert_allclose(a, torch.sigmoid(0.5 * z).numpy(), rtol=1e-6)


def test_pretraining_beats_scratch_in_the_static_arena():
    """Experiment C in miniature: 6 seeds from the bottom-left, 50 steps each."""
    cfg = HitlConfig()
    pre_min, scr_min, pre_hits, scr_hits = [], [], [], []
    for seed in range(6):
        pre = pretrain_from_config(cfg, seed)
        for pretrained, mins, hits in ((True, pre_min, pre_hits), (False, scr_min, scr_hits)):
            env = make_arena(start="bottom-left")
            ag = HitlAgent(
                env.observation_space,
                env.action_space,
                override(cfg, {"pretrain": pretrained}),
                seed,
                pretrained=pre,
            )
            run = run_robot(env, ag, 50, seed)
            mins.append(np.mean(run["mins"]))
            hits.append(sum(run["hits"]))
    # hitl-c, 20 seeds: 54.7 cm vs 13.4 cm mean minimum reading, 0 vs 12.4 collisions per run. A robot
    # that drives straight into the top wall averages 8.7 cm, one turning on the spot 16.5 cm, so 25 cm
    # needs real avoidance.
    assert np.mean(pre_min) > 25.0 and np.mean(pre_min) > np.mean(scr_min) + 10.0
    assert sum(pre_hits) < sum(scr_hits)


def test_device_field_is_checked_and_cuda_without_a_gpu_is_refused(monkeypatch):
    """``device`` like every torch agent (issue 17): a malformed spec names the field; "cuda" on a
    machine without one is an error, never a silent CPU fallback; cpu is the default (latency-bound)."""
    import pytest

    from teachbot.config import ConfigError

    assert HitlConfig().device == "cpu"
    with pytest.raises(ConfigError, match="device"):
        HitlConfig(device="gpu0")
    env = make_arena()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="cuda"):
        build_agent("hitl", env.observation_space, env.action_space, {"device": "cuda", "pretrain": "false"})
    ag = build_agent("hitl", env.observation_space, env.action_space, {"device": "auto", "pretrain": "false"})
    assert all(p.device.type == "cpu" for p in ag.net.parameters())
    assert all(t.device.type == "cpu" for t in ag.state_dict()["net"].values())
