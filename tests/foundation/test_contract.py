"""Contract tests that loop over the registry: every env, every agent.

Every env: passes gymnasium's env_checker, resets identically under a seed, returns finite
observations, and survives 10,000 random and adversarial actions (NaN, inf, huge, wrong shape,
wrong type) with clear InvalidActionErrors and 0 commands outside the robot's limits.
Every agent: state_dict survives torch.save / torch.load(weights_only=True) with identical actions.
"""

from __future__ import annotations

import io
import os
import time

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from teachbot.agents.base import build_agent
from teachbot.envs.base import RobotTaskEnv
from teachbot.registry import entries, make_env
from teachbot.safety import InvalidActionError

ENVS = sorted(entries("env"))
AGENTS = sorted(entries("agent"))
N_SAFETY = int(os.environ.get("TEACHBOT_SAFETY_ACTIONS", "10000"))


def _flat(obs):
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(v, float).ravel() for v in obs.values()])
    return np.asarray(obs, float).ravel()


@pytest.mark.parametrize("name", ENVS)
def test_env_checker(name):
    env = make_env(name)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("name", ENVS)
def test_seeded_reset_and_steps_are_identical(name):
    a, b = make_env(name), make_env(name)
    oa, _ = a.reset(seed=123)
    ob, _ = b.reset(seed=123)
    np.testing.assert_array_equal(_flat(oa), _flat(ob))
    a.action_space.seed(5)
    for _ in range(20):
        act = a.action_space.sample()
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(_flat(ra[0]), _flat(rb[0]))
        assert ra[1] == rb[1] and ra[2] == rb[2]
        assert np.isfinite(_flat(ra[0])).all(), f"{name}: non-finite observation"
        if ra[2] or ra[3]:
            break
    oc, _ = a.reset(seed=124)
    assert not np.array_equal(_flat(oc), _flat(oa)) or name.endswith("fixed"), f"{name}: seed ignored"


def _adversarial(space: gym.Space, rng: np.random.Generator):
    kind = rng.integers(8)
    if isinstance(space, gym.spaces.Discrete):
        return [space.n + 3, -1 - int(rng.integers(5)), 2.5, np.nan, "left", [0, 1], None, 10**9][kind]
    shape = space.shape
    a = rng.uniform(-1, 1, shape)
    if kind == 0:
        a.flat[rng.integers(a.size)] = np.nan
    elif kind == 1:
        a.flat[rng.integers(a.size)] = np.inf * rng.choice([-1, 1])
    elif kind == 2:
        return np.zeros((shape[0] + 1,) + shape[1:])
    elif kind == 3:
        return np.zeros((2,) + shape)
    elif kind == 4:
        return "forward"
    elif kind == 5:
        return None
    return a * 10 ** rng.uniform(0, 12)  # huge but finite: clipped, never a command outside limits


def _is_bad(space: gym.Space, a) -> bool:
    if isinstance(space, gym.spaces.Discrete):
        return not (isinstance(a, (int, np.integer)) and 0 <= a < space.n) and not (
            isinstance(a, float) and a.is_integer() and 0 <= a < space.n
        )
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        return True
    return arr.shape != space.shape or not np.isfinite(arr).all()


@pytest.mark.parametrize("name", ENVS)
def test_safety_random_and_adversarial_actions(name):
    env = make_env(name)
    base = env.unwrapped
    violations: list[str] = []
    if isinstance(base, RobotTaskEnv):  # audit every command reaching the robot
        limits = base.safety.limits
        real_command = base.robot.command

        def audited(target, **kw):
            t = np.asarray(target)
            if not (
                np.isfinite(t).all() and np.all(t >= limits.low - 1e-9) and np.all(t <= limits.high + 1e-9)
            ):
                violations.append(f"command {t} outside [{limits.low}, {limits.high}]")
            return real_command(target, **kw)

        base.robot.command = audited
    rng = np.random.default_rng(0)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    refused = stepped = 0
    t0 = time.perf_counter()
    for i in range(N_SAFETY):
        adversarial = rng.random() < 0.4
        a = _adversarial(env.action_space, rng) if adversarial else env.action_space.sample()
        bad = _is_bad(env.action_space, a)
        try:
            obs, r, term, trunc, info = env.step(a)
        except InvalidActionError as e:
            assert bad, f"{name}: valid action {a!r} refused: {e}"
            assert str(e), "error message must say what is wrong"
            refused += 1
            continue
        assert not bad, f"{name}: bad action {a!r} was executed"
        stepped += 1
        assert np.isfinite(_flat(obs)).all() and np.isfinite(r)
        if not isinstance(base, RobotTaskEnv) and not env.observation_space.contains(obs):
            violations.append(f"observation outside its space at step {i}")
        if term or trunc:
            obs, _ = env.reset(seed=i)
    env.close()
    assert violations == [], violations[:3]
    assert refused > 0.25 * N_SAFETY and stepped > 0.5 * N_SAFETY
    print(f"{name}: {stepped} steps, {refused} refusals, {time.perf_counter() - t0:.1f}s")


def _agent_env(agent_name: str):
    """The first env (point-reach first) on which the agent builds and acts."""
    cls = entries("agent")[agent_name].factory
    order = [cls.contract_env] + ENVS  # declared on Agent (default point-reach)
    for env_name in dict.fromkeys(order):
        env = make_env(env_name)
        try:
            ag = build_agent(agent_name, env.observation_space, env.action_space, {}, seed=0)
            obs, _ = env.reset(seed=0)
            ag.act(obs, explore=False)
            return env_name, env
        except (ValueError, TypeError, NotImplementedError, KeyError, AssertionError):
            env.close()
    raise AssertionError(f"agent {agent_name} builds on no registered env")


# planners at a tenth of their default search (the round trip is about the saved state, not the
# plan's quality): the model-based agents' 300 steps otherwise take about a minute each
SMALL_AGENT = {
    "pets": {"population": 20, "iterations": 2, "horizon": 5, "max_epochs": 5},
    "pets-head": {"population": 20, "iterations": 2, "horizon": 5, "max_epochs": 5},
}


@pytest.mark.parametrize("name", AGENTS)
def test_agent_state_round_trip_gives_identical_actions(name, tmp_path):
    from teachbot.train import Trainer

    env_name, env = _agent_env(name)
    small = SMALL_AGENT.get(name, {})
    t = Trainer(
        env_name,
        name,
        tmp_path / "run",
        {
            "agent": dict(small),
            "steps": 300,
            "learning_starts": 100,
            "batch_size": 32,
            "eval_every": 0,
            "eval_episodes": 1,
            "progress": False,
            "checkpoint_every": 10_000,
        },
    )
    t.train()  # so the saved state is trained, not freshly initialised
    buf = io.BytesIO()
    torch.save(t.agent.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    fresh = build_agent(name, env.observation_space, env.action_space, dict(small), seed=99)
    fresh.load_state_dict(state)
    obs, _ = env.reset(seed=7)
    for i in range(15):
        a1 = np.asarray(t.agent.act(obs, explore=False))
        a2 = np.asarray(fresh.act(obs, explore=False))
        np.testing.assert_array_equal(a1, a2)
        obs, _, term, trunc, _ = env.step(a1)
        if term or trunc:
            obs, _ = env.reset(seed=100 + i)
