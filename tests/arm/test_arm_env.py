"""arm-reach: spaces, reward, goal modes (Eq. 4.1), errors, safety filtering, determinism, IK reach."""

from __future__ import annotations

import time

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from teachbot import make_env
from teachbot.envs.arm.reach import FIXED_GOAL, WorkspaceError, sample_goal
from teachbot.robots.arm.kinematics import fk, ik
from teachbot.robots.arm.model import HOME, JOINT_HIGH
from teachbot.safety import InvalidActionError, SafetyError


def test_spaces_and_observation_layout():
    t0 = time.perf_counter()
    env = make_env("arm-reach")
    assert time.perf_counter() - t0 < 1.0  # default construction must stay cheap (contract)
    assert (
        env.action_space.shape == (4,)
        and env.action_space.low.min() == -1
        and env.action_space.high.max() == 1
    )
    obs, _ = env.reset(seed=0)
    assert (
        obs["observation"].shape == (8,)
        and obs["achieved_goal"].shape == (3,)
        and obs["desired_goal"].shape == (3,)
    )
    np.testing.assert_allclose(obs["observation"][:4], HOME, atol=1e-6)  # at rest at the start pose
    np.testing.assert_allclose(obs["observation"][4:], 0.0, atol=1e-6)
    np.testing.assert_allclose(obs["achieved_goal"], fk(HOME), atol=1e-6)
    assert env.observation_space.contains(obs)
    check_env(env.unwrapped, skip_render_check=True)


def test_compute_reward_vectorised_known_values():
    env = make_env("arm-reach").unwrapped
    achieved = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.0399, 0, 0], [0.04, 0, 0], [0, 0.03, 0.03]])
    r = env.compute_reward(achieved, np.zeros((5, 3)), {})
    np.testing.assert_array_equal(r, [0, -1, 0, 0, -1])  # 4 cm sphere, boundary inside; 4.24 cm outside
    assert r.dtype == np.float32


def test_reward_success_and_distance_at_the_goal_and_far_away():
    env = make_env("arm-reach")
    env.reset(seed=0, options={"goal": fk(HOME)})  # the goal is where the tool already is
    _, r, term, trunc, info = env.step(np.zeros(4, np.float32))
    # holding still, the tool sags under gravity by ~ (0.7 N m / kp) * 0.25 m, a few mm
    assert r == 0.0 and info["is_success"] == 1.0 and info["distance"] < 0.01 and not term and not trunc
    env.reset(seed=0, options={"goal": [0.0, 0.2, 0.15]})
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert r == -1.0 and info["is_success"] == 0.0
    np.testing.assert_allclose(info["distance"], np.linalg.norm(fk(HOME) - [0.0, 0.2, 0.15]), atol=0.01)


def test_step_rewards_equal_compute_reward_on_the_trajectory():
    env = make_env("arm-reach", goal_mode="fixed")
    obs, _ = env.reset(seed=1, options={"goal": fk(HOME) + [0.03, 0.0, -0.03]})
    env.action_space.seed(1)
    ach, des, rew = [], [], []
    for _ in range(30):
        obs, r, *_ = env.step(env.action_space.sample() * 0.3)
        ach.append(obs["achieved_goal"]), des.append(obs["desired_goal"]), rew.append(r)
    got = env.unwrapped.compute_reward(np.array(ach), np.array(des), {})
    np.testing.assert_array_equal(got, rew)
    assert 0 < -sum(rew) < 30  # the goal is 4.2 cm away: some steps in, some out (a non-vacuous check)


def _eq41(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.linalg.norm(g, axis=1)
    return r, np.arccos(np.clip(g[:, 2] / r, -1, 1))  # radius, polar angle |theta|


def test_goal_modes_follow_eq_4_1(rng):
    sphere = np.array([sample_goal("sphere", rng) for _ in range(400)])
    r, th = _eq41(sphere)
    assert np.all((r >= 0.18 - 1e-12) & (r <= 0.30 + 1e-12)) and np.all(th <= np.pi / 3 + 1e-12)
    assert (sphere[:, 0] < 0).mean() > 0.3 and (sphere[:, 0] > 0).mean() > 0.3  # all round the arm
    assert r.min() < 0.19 and r.max() > 0.29 and th.max() > 1.0  # the whole range is used
    front = np.array([sample_goal("front", rng) for _ in range(400)])
    r, th = _eq41(front)
    assert np.all(front[:, 0] >= 0) and np.all((r >= 0.18) & (r <= 0.30)) and np.all(th <= np.pi / 3 + 1e-12)
    assert front[:, 1].min() < -0.15 and front[:, 1].max() > 0.15  # the full 180 degrees in front
    env = make_env("arm-reach", goal_mode="fixed")
    goals = {tuple(env.reset(seed=s)[0]["desired_goal"]) for s in range(5)}
    assert goals == {tuple(FIXED_GOAL.astype(np.float32))}


def test_nan_action_and_out_of_workspace_goal_give_clear_errors():
    env = make_env("arm-reach")
    obs, _ = env.reset(seed=0)
    q_before = env.unwrapped.robot.data.qpos.copy()
    with pytest.raises(InvalidActionError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], np.float32))
    np.testing.assert_array_equal(env.unwrapped.robot.data.qpos, q_before)  # nothing moved
    with pytest.raises(InvalidActionError, match="shape"):
        env.step(np.zeros(3, np.float32))
    for bad in ([0.6, 0.0, 0.2], [0.2, 0.0, -0.05], [0.0, 0.0, 0.5]):
        with pytest.raises(WorkspaceError, match="outside the OpenMANIPULATOR-X workspace"):
            env.reset(options={"goal": bad})
    with pytest.raises(WorkspaceError, match="3 finite"):
        env.reset(options={"goal": [0.1, np.nan, 0.1]})


def test_action_scaling_and_safety_filter():
    env = make_env("arm-reach", action_scale=0.1)
    base = env.unwrapped
    sent: list[np.ndarray] = []
    real = base.robot.command
    base.robot.command = lambda t, **kw: (sent.append(np.array(t)), real(t, **kw))[1]
    env.reset(seed=0)
    env.step(np.array([1.0, -0.5, 0.0, 0.25], np.float32))
    np.testing.assert_allclose(sent[-1], HOME + [0.1, -0.05, 0.0, 0.025], atol=1e-6)
    q = base.robot_state.positions.copy()  # the reading the next command is computed from
    env.step(np.array([1e9, -1e9, 1e9, -1e9]))  # huge: clipped to the action box, i.e. +-0.1 rad
    np.testing.assert_allclose(sent[-1], q + [0.1, -0.1, 0.1, -0.1], atol=1e-12)
    start = np.array([JOINT_HIGH[0] - 0.03, 0.0, 0.0, 0.0])
    env.reset(seed=0, options={"start": start})
    env.step(np.array([1.0, 0.0, 0.0, 0.0], np.float32))
    assert sent[-1][0] == pytest.approx(JOINT_HIGH[0])  # clipped at the joint range, not 0.07 beyond


def test_effort_lockdown_terminates_and_blocks_until_reset():
    env = make_env("arm-reach", effort_limit=0.05)  # below the gravity load: trips at once
    env.reset(seed=0)
    _, _, term, _, info = env.step(np.ones(4, np.float32))
    assert term and info["lockdown"] and "over limit" in info["lockdown_reason"]
    with pytest.raises(SafetyError, match="locked down"):
        env.step(np.zeros(4, np.float32))
    env.reset(seed=0)  # a reset clears the lockdown: the next step runs (and trips again)
    assert not env.unwrapped.safety.lockdown
    _, _, term, _, _ = env.step(np.zeros(4, np.float32))
    assert term


def test_seeded_determinism_and_seed_sensitivity():
    def run(seed: int) -> np.ndarray:
        env = make_env("arm-reach", dynamics_randomization=True)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(3)
        out = [np.concatenate(list(obs.values()))]
        for _ in range(25):
            obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            out.append(np.concatenate(list(obs.values())))
        return np.array(out)

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_commanding_the_ik_solution_reaches_the_goal(rng):
    """The analytic IK and the MuJoCo arm agree: servoing to IK(goal) puts the tool within 1 cm."""
    from teachbot.robots.arm.sim import SimArm

    arm = SimArm()
    goals = [sample_goal("sphere", rng) for _ in range(5)]
    for g in goals:
        q, ok = ik(g, q_ref=HOME)
        assert ok
        arm.reset(HOME)
        for _ in range(30):  # 1.5 s to settle
            arm.command(q)
        err = np.linalg.norm(arm.read().sensors["tool"] - g)
        assert err < 0.01, (g, err)  # residual: gravity sag / kp and frictionloss / kp, ~mm


@pytest.mark.parametrize("name, min_success", [("arm-reach", 1.0), ("arm-reach-real", 0.9)])
def test_ik_baseline_solves_sphere_goals_within_an_episode(name, min_success):
    """The task is solvable in 50 steps through the env's own actions and safety layer: the IK
    baseline reaches all 12 sim goals (measured 30/30) and >= 90% on the delayed real arm
    (measured 29/30; the slowest goals lie behind the arm, ~3 rad of yaw away)."""
    from teachbot.robots.arm.ik_policy import IKPolicy

    env = make_env(name)
    succ, dist = [], []
    for ep in range(12):
        pol = IKPolicy()
        obs, _ = env.reset(seed=100 + ep)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(pol(obs))
            done = term or trunc
        succ.append(info["is_success"]), dist.append(info["distance"])
    assert np.mean(succ) >= min_success, (succ, dist)
    assert np.median(dist) < 0.01  # where it arrives, it is within ~mm (gravity sag, noise)


def test_arm_reach_rest_refuses_bad_driver_fields_before_starting_its_server(monkeypatch):
    """A misspelt or bad driver field names itself, and no fake server thread was started for it."""
    from teachbot.config import ConfigError
    from teachbot.robots.arm.server import app as server_app

    started: list[object] = []
    real_enter = server_app.ServerThread.__enter__
    monkeypatch.setattr(
        server_app.ServerThread, "__enter__", lambda self: (started.append(self), real_enter(self))[1]
    )
    with pytest.raises(ConfigError, match=r"unknown driver field\(s\) \['timeot'\].*read_retries"):
        make_env("arm-reach-rest", timeot=1.0)
    with pytest.raises(ConfigError, match="read_retries=99"):
        make_env("arm-reach-rest", read_retries=99)
    assert started == []
    env = make_env("arm-reach-rest", timeout=3.0)  # a good field still builds (and starts the fake)
    try:
        assert len(started) == 1 and env.unwrapped.rest.cfg.timeout == 3.0
    finally:
        env.close()
