"""EBNN through the foundation Trainer, and a small learning run with a threshold."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig, default_models
from teachbot.envs.nav.marker import NavMarkerEnv
from teachbot.experiments.ebnn import greedy_test, learn

torch.set_num_threads(1)  # tiny nets; threads only contend on the shared 2-core machine


@pytest.mark.slow  # ~10 s alone, 45 s measured on the shared machine
def test_trainer_replays_every_episode(tmp_path):
    from teachbot.train import Trainer

    t = Trainer(
        "nav-marker",
        "ebnn",
        tmp_path / "run",
        {
            "steps": 40,
            "agent.models_examples": 300,
            "agent.fit_steps": 3,
            "progress": False,
            "eval_every": 0,
            "eval_episodes": 2,
            "checkpoint_every": 10_000,
        },
    )
    t.train()
    ag = t.agent
    assert len(ag.episodes) == t.buffer.n_episodes == t.episode
    assert sum(len(e["action"]) for e in ag.episodes) == t.step == 40
    assert (tmp_path / "run" / "checkpoint.pt").is_file() or any((tmp_path / "run").rglob("*.pt"))


@pytest.mark.slow
def test_ebnn_learns_the_static_marker():
    models = default_models("A", 1500, seed=0)
    env = NavMarkerEnv()
    ag = EBNNAgent(env.observation_space, env.action_space, EBNNConfig(), seed=0, models=models)
    run = learn(ag, {"room": "A", "marker": "fixed"}, seed=0, max_episodes=20, streak=5, keep=(), stop=False)
    res = greedy_test(ag, 40, seed=0, room="A", marker="fixed")
    # a random policy reaches the marker in 13 % of episodes here (400 starts, issue-13 simulator);
    # after 20 episodes the greedy EBNN controller must do far better (measured, seeds 0-4 of this
    # set-up: 0.725, 0.90, 0.575, 0.775, 0.975; seed 0 is the one tested)
    assert res["success_rate"] >= 0.6, (res["success_rate"], run["success"])
    # and so must the exploring learner over its last 10 episodes: measured 0.6 (seed 0) and 0.5-0.9
    # on seeds 0-4 (issue 13, round 2; ε-greedy episodes of ~8 actions contain a random action
    # about half the time, so this stays below the greedy rate). 4 of 10 is below every measured
    # value; a random policy (13 %) gets 4 or more of 10 with probability 0.03
    assert np.mean(run["success"][-10:]) >= 0.4, run["success"]


class _CountingSteerer:
    """A stand-in learner for :func:`learn`: random actions for its first ``n_random`` episodes,
    then it steers by the camera's population code (the brightest camera value's bearing); its
    one "weight" counts the episodes it was given, so the criterion snapshot can be checked."""

    def __init__(self, n_random: int):
        self.q = torch.nn.Linear(1, 1, bias=False)
        torch.nn.init.zeros_(self.q.weight)
        self.n_random, self.rng = n_random, np.random.default_rng(0)

    def act(self, obs, explore):
        from teachbot.envs.nav.world import TURN_DEG

        if self.q.weight.item() < self.n_random:
            return int(self.rng.integers(7))
        bearing = np.linspace(-90, 90, 12)[int(np.argmax(obs[34:]))]
        return int(np.argmin(np.abs(TURN_DEG - 0.8 * bearing)))

    def add_episode(self, *episode):
        with torch.no_grad():
            self.q.weight += 1.0


def test_learn_goes_on_after_the_criterion_with_the_same_learning_episode():
    kw = dict(env_kwargs={"room": "A", "marker": "fixed"}, seed=3, max_episodes=14, streak=3, keep=())
    stopped = learn(_CountingSteerer(4), stop=True, **kw)
    full = learn(_CountingSteerer(4), stop=False, **kw)
    n = stopped["learned_at"]
    # seed 3: the 4 random episodes fail, the camera steerer then succeeds every time (measured)
    assert n == full["learned_at"] == 4
    assert full["success"] == [0.0] * 4 + [1.0] * 10
    assert len(stopped["success"]) == n + 3 and len(full["success"]) == 14
    assert full["success"][: n + 3] == stopped["success"]  # same episodes up to the criterion
    # the snapshot is the controller after the n + 3 episodes that met the criterion
    for r in (stopped, full):
        assert r["q_at_criterion"]["weight"].item() == n + 3
