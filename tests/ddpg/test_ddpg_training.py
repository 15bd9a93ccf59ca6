"""DDPG+HER through the foundation Trainer: seeded determinism and a small learning run."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from teachbot.train import Trainer

FAST = {
    "agent.hidden": "(64, 64)",
    "her_strategy": "future",
    "update_schedule": "episode",
    "gradient_steps": 10,
    "learning_starts": 100,
    "batch_size": 64,
    "progress": False,
    "save_buffer": False,
}


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_two_runs_with_one_seed_are_identical(tmp_path):
    out = []
    for name in ("a", "b"):
        t = Trainer(
            "point-reach",
            "ddpg",
            tmp_path / name,
            {**FAST, "steps": 400, "eval_every": 200, "eval_episodes": 3},
        )
        t.train()
        out.append(rows(tmp_path / name / "episodes.csv"))
    assert len(out[0]) == 20
    keys = ("return", "critic_loss", "actor_loss", "q_mean")
    assert [[r.get(k) for k in keys] for r in out[0]] == [[r.get(k) for k in keys] for r in out[1]]
    assert any(r.get("critic_loss") for r in out[0])  # updates did happen


@pytest.mark.slow
def test_learns_fixed_goal_point_reach(tmp_path):
    """point-reach, fixed goal, 2,000 env steps (100 episodes, 20 gradient steps each). A random
    policy ends inside the 0.1 goal disc in under 5% of episodes (checked below: the disc is ~0.8% of
    the start square). Measured: seeds 0, 1, 2 all reach eval success 1.0 by 1,600 steps (0 at 800),
    so >= 0.8 over 20 eval episodes at 2,000 steps leaves room for noise."""
    t = Trainer(
        "point-reach",
        "ddpg",
        tmp_path / "run",
        {
            **FAST,
            "gradient_steps": 20,
            "steps": 2000,
            "eval_every": 2000,
            "eval_episodes": 20,
            "env.fixed_goal": "true",
        },
    )
    res = t.train()
    assert res["success_rate"] >= 0.8
    rnd = Trainer(
        "point-reach",
        "random",
        tmp_path / "rnd",
        {"steps": 20, "eval_episodes": 100, "progress": False, "env.fixed_goal": "true"},
    )
    base = rnd.train()
    assert base["success_rate"] < 0.05, base["success_rate"]
    assert np.isfinite(res["return_mean"])
