"""The one rollout loop: seeds, budgets, callbacks, stops, errors and the agent's reset() hook."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.agents.base import Agent, build_agent
from teachbot.buffers import LatestSampler, ReplayBuffer, ReplayRequest
from teachbot.config import ConfigError
from teachbot.envs.point import make_point_reach
from teachbot.rollout import Callback, EpisodeEnd, Step, episode_seed, rollout


class Recorder(Callback):
    def __init__(self, stop_at: int | None = None):
        self.events: list[tuple] = []
        self.stop_at = stop_at
        self.steps = 0

    def on_episode_start(self, episode, obs, info):
        self.events.append(("start", episode))

    def on_step(self, step: Step):
        self.steps += 1
        self.events.append(("step", step.episode, step.t, step.total, step.cut))

    def on_episode_end(self, ep: EpisodeEnd):
        self.events.append(("end", ep.episode, ep.length, ep.done, ep.stopped))

    def should_stop(self):
        return self.stop_at is not None and self.steps >= self.stop_at


def greedy(obs):
    return np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1, 1)


def test_episodes_use_the_documented_reset_seeds_and_reproduce():
    env = make_point_reach(max_episode_steps=5)
    a = rollout(env, greedy, n_episodes=3, seed=7, stream=1)
    b = rollout(env, greedy, n_episodes=3, seed=7, stream=1)
    assert a.seeds == [episode_seed(7, i, 1) for i in range(3)] and a.returns == b.returns
    assert a.lengths == [5, 5, 5] and a.steps == 15
    # by hand: the same three episodes with the plain gymnasium loop
    for i, s in enumerate(a.seeds):
        obs, _ = env.reset(seed=s)
        ret = 0.0
        for _ in range(5):
            obs, r, *_ = env.step(greedy(obs))
            ret += r
        assert ret == a.returns[i]
        np.testing.assert_array_equal(obs["achieved_goal"], a.final_obs[i]["achieved_goal"])


def test_step_budget_cuts_the_last_episode_and_callbacks_run_in_order():
    env = make_point_reach(max_episode_steps=4)
    rec = Recorder()
    res = rollout(env, greedy, n_steps=6, seed=0, first_episode=10, callbacks=[rec])
    assert res.lengths == [4, 2] and res.steps == 6
    starts = [e for e in rec.events if e[0] == "start"]
    ends = [e for e in rec.events if e[0] == "end"]
    assert starts == [("start", 10), ("start", 11)]
    assert ends == [("end", 10, 4, True, False), ("end", 11, 2, False, False)]
    steps = [e for e in rec.events if e[0] == "step"]
    assert [s[4] for s in steps] == [False, False, False, True, False, True]  # truncation, then budget
    assert [s[3] for s in steps] == [1, 2, 3, 4, 5, 6]


def test_should_stop_ends_after_the_present_step_and_closes_the_episode():
    rec = Recorder(stop_at=3)
    res = rollout(make_point_reach(max_episode_steps=10), greedy, n_episodes=5, seed=0, callbacks=[rec])
    assert res.stopped and res.lengths == [3]
    assert rec.events[-1] == ("end", 0, 3, False, True)


def test_an_error_reaches_on_episode_error_then_propagates():
    class Boom(Exception):
        pass

    seen = []

    class Catch(Callback):
        def on_episode_error(self, episode, error):
            seen.append((episode, type(error).__name__))

    calls = {"n": 0}

    def policy(obs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise Boom("robot fell over")
        return greedy(obs)

    with pytest.raises(Boom):
        rollout(make_point_reach(), policy, n_episodes=2, seed=0, callbacks=[Catch()])
    assert seen == [(0, "Boom")]


def test_rollout_refuses_an_endless_loop():
    with pytest.raises(ValueError, match="never end"):
        rollout(make_point_reach(), greedy)


def test_agent_reset_runs_at_every_episode_start():
    """PETS forgets its warm-start plan in reset(): an evaluation episode never starts from the
    previous episode's plan (the issue-15 bug)."""
    env = make_point_reach(max_episode_steps=3)
    agent = build_agent(
        "pets",
        env.observation_space,
        env.action_space,
        {"hidden": 8, "layers": 1, "population": 10, "elites": 2, "horizon": 2, "iterations": 1},
    )
    buf = ReplayBuffer(100, env.observation_space, env.action_space)
    rollout(env, lambda o: env.action_space.sample(), n_episodes=2, seed=0, callbacks=[_Store(buf)])
    agent.train_model(*agent.dataset(buf))
    plans_at_start = []

    class Spy(Callback):
        def on_episode_start(self, episode, obs, info):
            plans_at_start.append(agent.prev_plan)

    rollout(env, agent, n_episodes=2, seed=1, callbacks=[Spy()])
    assert agent.prev_plan is not None  # the agent planned (and kept its last plan) ...
    assert plans_at_start == [None, None]  # ... but every episode started without one


class _Store(Callback):
    def __init__(self, buf):
        self.buf = buf

    def on_step(self, s):
        self.buf.add(s.obs, s.action, s.reward, s.next_obs, s.terminated, s.cut)


def test_declared_hooks_have_defaults_on_the_base_class():
    assert Agent.reset is not None and Agent.contract_env == "point-reach"
    from teachbot.agents.pets.agent import PETSAgent
    from teachbot.agents.random_agent import RandomAgent

    assert PETSAgent.uses_random_warmup() and RandomAgent.uses_random_warmup() is False
    assert PETSAgent.reset_plan is PETSAgent.reset  # the old name still works


def test_latest_sampler_hands_out_the_newest_transition_once_or_always():
    env = make_point_reach()
    buf = ReplayBuffer(4, env.observation_space, env.action_space)
    rng = np.random.default_rng(0)
    once, always = LatestSampler(once=True), LatestSampler(once=False)
    obs, _ = env.reset(seed=0)
    for i in range(6):  # wraps the ring of 4
        nobs, r, term, trunc, _ = env.step(np.full(2, 0.1 * i, np.float32))
        buf.add(obs, np.full(2, 0.1 * i), r, nobs, term, trunc)
        obs = nobs
        b = once.sample(buf, 32, rng)
        assert len(b.action) == 1 and np.allclose(b.action[0], 0.1 * i)
        assert len(once.sample(buf, 32, rng).action) == 0  # nothing new: empty
        assert np.allclose(always.sample(buf, 32, rng).action[0], 0.1 * i)
        assert np.allclose(always.sample(buf, 32, rng).action[0], 0.1 * i)


def test_her_is_the_agents_replay_choice_and_owners_of_their_replay_refuse_it():
    env = make_point_reach()
    ddpg = build_agent("ddpg", env.observation_space, env.action_space, {"hidden": (8,)})
    from teachbot.agents.her import HERSampler

    s = ddpg.make_sampler(env, ReplayRequest("future", 4))
    assert isinstance(s, HERSampler) and s.strategy == "future" and s.k == 4
    assert type(ddpg.make_sampler(env, ReplayRequest())).__name__ == "UniformSampler"
    from teachbot.registry import make_env

    arena = make_env("arena")
    hitl = build_agent("hitl", arena.observation_space, arena.action_space, {"pretrain_epochs": 1})
    with pytest.raises(ConfigError, match="her_strategy='future'.*does not apply"):
        hitl.make_sampler(arena, ReplayRequest("future", 4))
    assert isinstance(hitl.make_sampler(arena, ReplayRequest()), LatestSampler)
