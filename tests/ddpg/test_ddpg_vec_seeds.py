"""``--seeds N``: N seeds of DDPG+HER trained in one process are each bit-identical to a single run.

Small budget (arm-reach, 64-unit nets, 300 steps = 6 episodes, 10 gradient steps per episode with
the Table 4.1 batch of 256, 2 evaluations) — enough to cover random warm-up, update rounds through the
stacked networks, normaliser updates, evaluation, checkpoints and per-seed run folders.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from teachbot.agents.ddpg import DDPGAgent, DDPGConfig
from teachbot.agents.ddpg.agent import stack_agents
from teachbot.config import ConfigError
from teachbot.io import load_torch
from teachbot.train import Trainer
from teachbot.train_vec import VecTrainer, runs_of, train_seeds

OV = {
    "steps": 300,
    "agent.hidden": "(64, 64)",
    "agent.device": "cpu",
    "her_strategy": "future",
    "update_schedule": "episode",
    "gradient_steps": 10,
    "learning_starts": 100,
    "eval_every": 150,
    "eval_episodes": 2,
    "checkpoint_every": 150,
    "progress": False,
    "save_buffer": False,
}


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def assert_same_run(vec, solo, s, updates):
    """Two run folders of seed ``s`` hold bitwise the same CSVs, networks, Adam moments and RNGs."""
    for name in ("episodes.csv", "eval.csv"):
        assert rows(vec / name) == rows(solo / name), (s, name)
    a = load_torch(vec / "checkpoints" / "last.pt")
    b = load_torch(solo / "checkpoints" / "last.pt")
    for net in ("actor", "critic", "actor_target", "critic_target"):
        for key, t in a["agent"][net].items():
            assert torch.equal(t, b["agent"][net][key]), (s, net, key)  # bitwise, not approx
    for opt in ("actor_opt", "critic_opt"):
        for m in ("exp_avg", "exp_avg_sq"):
            for m1, m2 in zip(a["agent"][opt][m], b["agent"][opt][m]):
                assert torch.equal(m1, m2), (s, opt, m)
    assert a["trainer"]["rng"] == b["trainer"]["rng"] and a["agent"]["rng"] == b["agent"]["rng"]
    assert a["trainer"]["updates"] == b["trainer"]["updates"] == updates


@pytest.mark.parametrize("seed_threads", [1, 2])
def test_vec_seeds_bit_identical_to_single_runs(tmp_path, seed_threads):
    """1 thread: one stacked update of all seeds; 2 threads: seed groups [3, 0] and [7] stepped by
    two threads at once (each kernel 1-threaded)."""
    seeds = [3, 0, 7]
    vt = VecTrainer("arm-reach", "ddpg", tmp_path / "vec", seeds, OV, seed_threads=seed_threads)
    assert vt.seed_threads == seed_threads and torch.get_num_threads() == 1
    vt.train()
    for s in (3, 7):  # the first and the last of the stack
        Trainer("arm-reach", "ddpg", tmp_path / f"solo{s}", {**OV, "seed": s}).train()
        # episodes ending at steps 100..300: 5 rounds x 10
        assert_same_run(tmp_path / "vec" / f"s{s}", tmp_path / f"solo{s}", s, updates=50)
    e3, e7 = rows(tmp_path / "vec" / "s3" / "episodes.csv"), rows(tmp_path / "vec" / "s7" / "episodes.csv")
    assert [r["critic_loss"] for r in e3] != [r["critic_loss"] for r in e7]  # seeds really differ


def test_train_seeds_with_env_overrides(tmp_path):
    """The experiment entry point: env.* overrides (randomised dynamics, front goals) reach every
    seed's env exactly as in a single run; it returns each seed's agent, checkpoint and folder."""
    ov = {
        **OV,
        "steps": 150,
        "agent.hidden": "(32, 32)",
        "gradient_steps": 5,
        "learning_starts": 50,
        "eval_every": 150,
        "env.dynamics_randomization": True,
        "env.goal_mode": "front",
        "env.max_episode_steps": 25,
    }
    runs = train_seeds(tmp_path / "vec", [5, 6], ov, seed_threads=2)
    assert [r.seed for r in runs] == [5, 6]
    Trainer("arm-reach", "ddpg", tmp_path / "solo6", {**ov, "seed": 6}).train()
    assert_same_run(tmp_path / "vec" / "s6", tmp_path / "solo6", 6, updates=25)  # 5 rounds x 5
    r6 = runs[1]
    assert r6.checkpoint == tmp_path / "vec" / "s6" / "checkpoints" / "last.pt" and r6.checkpoint.is_file()
    assert r6.run_dir == tmp_path / "vec" / "s6" and set(r6.last_eval) >= {"success_rate", "return_mean"}
    cfg = load_torch(r6.checkpoint)
    solo = DDPGAgent(r6.agent.observation_space, r6.agent.action_space, r6.agent.config, seed=6)
    solo.load_state_dict(cfg["agent"])
    obs = r6.agent.observation_space.sample()
    assert np.array_equal(r6.agent.act(obs, explore=False), solo.act(obs, explore=False))
    with pytest.raises(ConfigError, match="seed=3"):
        train_seeds(tmp_path / "x", [0], {"seed": 3})


def test_subset_updates_match_and_runs_of():
    """Seeds updated in groups (lo:hi) give the same numbers as updating each alone."""
    from gymnasium import spaces

    obs = spaces.Dict(
        {
            k: spaces.Box(-5, 5, (n,), np.float32)
            for k, n in (("observation", 3), ("achieved_goal", 2), ("desired_goal", 2))
        }
    )
    act = spaces.Box(-1, 1, (2,), np.float32)
    cfg = DDPGConfig(hidden=(32, 32), device="cpu")
    stacked = [DDPGAgent(obs, act, cfg, seed=s) for s in range(4)]
    solo = [DDPGAgent(obs, act, cfg, seed=s) for s in range(4)]
    core = stack_agents(stacked)
    g = torch.Generator().manual_seed(0)
    for lo, hi in ((0, 4), (1, 3), (3, 4), (0, 4)):
        x, x2 = torch.randn(hi - lo, 16, 5, generator=g), torch.randn(hi - lo, 16, 5, generator=g)
        a = torch.rand(hi - lo, 16, 2, generator=g) * 2 - 1
        r, d = -torch.randint(0, 2, (hi - lo, 16), generator=g).float(), torch.zeros(hi - lo, 16)
        core.update(x, a, r, x2, d, lo, hi)
        core.soft_update(lo, hi)
        for k in range(lo, hi):
            solo[k].update_tensors(x[k - lo], a[k - lo], r[k - lo], x2[k - lo], d[k - lo])
    for k in range(4):
        for p, q in zip(stacked[k].critic_t.parameters(), solo[k].critic_t.parameters()):
            assert torch.equal(p, q), k
    assert runs_of(np.array([True, True, False, True])) == [(0, 2), (3, 4)]


def test_seed_threads_default_to_agent_threads(tmp_path):
    """``--seeds N --set agent.threads=2``: two seed groups, kernels 1-threaded (bit-identical)."""
    try:
        vt = VecTrainer("arm-reach", "ddpg", tmp_path, [0, 1, 2], {**OV, "agent.threads": 2})
        assert vt.seed_threads == 2 and torch.get_num_threads() == 1
        assert VecTrainer("arm-reach", "ddpg", tmp_path, [0], {**OV, "agent.threads": 2}).seed_threads == 1
    finally:
        torch.set_num_threads(1)


def test_vec_seeds_reject_other_agents_and_envs(tmp_path):
    with pytest.raises(ConfigError, match="point-reach"):
        VecTrainer("point-reach", "ddpg", tmp_path, [0, 1], OV)
    with pytest.raises(ConfigError, match="distinct"):
        VecTrainer("arm-reach", "ddpg", tmp_path, [1, 1], OV)
    with pytest.raises(ConfigError, match="seed_threads=0"):
        VecTrainer("arm-reach", "ddpg", tmp_path, [0, 1], OV, seed_threads=0)
