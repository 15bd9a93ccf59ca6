"""``pets-head`` (issue 12, round 3): PETS in the joint state, cost through a learned joints -> latent head."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.pets.latent_head import PETSHeadAgent, PETSHeadConfig
from teachbot.buffers import ReplayBuffer

SMALL = {
    "hidden": 16,
    "layers": 2,
    "population": 20,
    "elites": 4,
    "horizon": 4,
    "max_epochs": 3,
    "threads": 1,
}
#: round 3's head settings, explicit (the defaults may change with round 4's pre-registered test)
ROUND3 = {"head_ensemble": 1, "head_beta": 0.0, "terminal_weight": 0.0, "head_hidden": 64}


def spaces(obs_dim=8, goal_dim=9):
    box = lambda n: gym.spaces.Box(-10.0, 10.0, (n,), np.float32)  # noqa: E731
    obs = gym.spaces.Dict(
        {"observation": box(obs_dim), "achieved_goal": box(goal_dim), "desired_goal": box(goal_dim)}
    )
    return obs, gym.spaces.Box(-1.0, 1.0, (4,), np.float32)


def latent_of(q: np.ndarray) -> np.ndarray:
    """A smooth, nonlinear stand-in for the embedding of the camera frame of joint angles q."""
    return np.stack([np.cos(q[..., 0]) * q[..., 1], np.sin(q[..., 0]), q[..., 2] ** 2, q[..., 3], *q[..., :4].T]
                    + [q[..., 1] - q[..., 2]], -1).astype(np.float32)  # fmt: skip


def filled_buffer(n=400, seed=0):
    rng = np.random.default_rng(seed)
    obs_space, act_space = spaces()
    buf = ReplayBuffer(1000, obs_space, act_space)
    for i in range(n):
        q = rng.uniform(-1, 1, 4)
        a = rng.uniform(-1, 1, 4)
        q2 = q + 0.1 * a
        o = {"observation": np.r_[q, np.zeros(4)].astype(np.float32), "achieved_goal": latent_of(q),
             "desired_goal": latent_of(np.zeros(4))}  # fmt: skip
        o2 = {**o, "observation": np.r_[q2, a].astype(np.float32), "achieved_goal": latent_of(q2)}
        buf.add(o, a.astype(np.float32), 0.0, o2, False, (i + 1) % 50 == 0)
    return buf


def test_the_model_state_is_the_observation_only_and_q1_is_not_a_dynamics_input():
    obs_space, act_space = spaces()
    ag = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**SMALL, state_frame="arm_yaw", head_inputs=4))
    assert ag.state_dim == 8 and ag.head_in == 4
    x, y = ag.dataset(filled_buffer(60))
    assert x.shape == (60, 8 + 4) and y.shape == (60, 8)
    assert torch.all(x[:, 0] == 0) and torch.any(x[:, 1] != 0)  # q1 zeroed (arm_yaw), q2 kept
    ag.train_model(x, y)
    assert torch.all(ag._folded.weights[0][:, 0, :] == 0)


def test_the_head_learns_the_latent_from_the_joints_and_the_cost_is_its_distance_to_the_goal():
    obs_space, act_space = spaces()
    ag = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**SMALL, **ROUND3, head_inputs=4, head_steps=200))
    buf = filled_buffer()
    x, y = ag.head_pairs(buf)
    assert x.shape == (800, 4) and y.shape == (800, 9)
    before = float((((ag.head(x) - y) / y.std(0)) ** 2).mean().detach())
    for _ in range(5):
        mse = ag.fit_head(x, y)["head_mse"]
    assert before > 0.5 and mse < 0.05, (before, mse)  # standardised MSE: 1.0 is predicting the mean
    # held-out joint angles: the head generalises inside the range it saw
    q = torch.as_tensor(np.random.default_rng(5).uniform(-0.9, 0.9, (200, 4)), dtype=torch.float32)
    with torch.no_grad():
        err = ((ag.head(q) - torch.as_tensor(latent_of(q.numpy()))) / y.std(0)) ** 2
    assert float(err.mean()) < 0.1
    goal = latent_of(np.zeros(4))
    cost = ag._cost({"observation": np.zeros(8, np.float32), "desired_goal": goal})
    states = torch.as_tensor(np.c_[q.numpy(), np.zeros((200, 4))], dtype=torch.float32)
    with torch.no_grad():  # as the planner calls it
        c = cost(states, torch.zeros(200, 4))
        want = torch.linalg.vector_norm(ag.head(q) - torch.as_tensor(goal), dim=-1)
    torch.testing.assert_close(c, want)
    # the cost orders poses by their distance to the goal pose in the latent the head learned
    true = np.linalg.norm(latent_of(q.numpy()) - goal, axis=-1)
    from scipy.stats import spearmanr

    assert spearmanr(c.numpy(), true).statistic > 0.95


def test_episode_end_refits_model_and_head_and_the_state_round_trips():
    obs_space, act_space = spaces()
    cfg = {**SMALL, **ROUND3, "head_inputs": 4, "head_steps": 20}
    ag = build_agent("pets-head", obs_space, act_space, cfg, seed=3)
    stats = ag.on_episode_end(filled_buffer(100))
    assert "head_mse" in stats and ag.trained and ag.head_fitted
    fresh = build_agent("pets-head", obs_space, act_space, cfg, seed=99)
    fresh.load_state_dict(ag.state_dict())
    obs = {"observation": np.full(8, 0.3, np.float32), "achieved_goal": latent_of(np.full(4, 0.3)),
           "desired_goal": latent_of(np.zeros(4))}  # fmt: skip
    np.testing.assert_array_equal(ag.act(obs, explore=False), fresh.act(obs, explore=False))


@pytest.mark.parametrize(
    ("obs_dim", "cfg", "why"),
    [
        (6, {"state_frame": "arm_yaw"}, "8-d observation"),
        (8, {"head_inputs": 9}, "head_inputs=9"),
    ],
)
def test_bad_settings_are_named(obs_dim, cfg, why):
    obs_space, act_space = spaces(obs_dim)
    with pytest.raises(ValueError, match=why):
        PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**cfg))


def test_a_box_observation_is_refused_by_name():
    with pytest.raises(TypeError, match="dict observation"):
        PETSHeadAgent(gym.spaces.Box(-1, 1, (4,)), spaces()[1])


# -- round 4: head ensemble with a disagreement penalty, terminal cost --------------------------------


def _goal_obs():
    return {"observation": np.zeros(8, np.float32), "desired_goal": latent_of(np.zeros(4))}


def test_the_ensembles_disagreement_is_larger_off_data_than_on_data():
    obs_space, act_space = spaces()
    ag = PETSHeadAgent(
        obs_space, act_space, PETSHeadConfig(**SMALL, **{**ROUND3, "head_ensemble": 5}, head_inputs=4)
    )
    x, y = ag.head_pairs(filled_buffer())  # joint angles in [-1, 1] (+ 0.1 steps)
    for _ in range(5):
        stats = ag.fit_head(x, y)
    assert stats["head_spread"] > 0
    rng = np.random.default_rng(7)
    on = torch.as_tensor(rng.uniform(-0.8, 0.8, (300, 4)), dtype=torch.float32)
    off = torch.as_tensor(
        rng.uniform(2.5, 3.5, (300, 4)) * rng.choice([-1, 1], (300, 4)), dtype=torch.float32
    )
    with torch.no_grad():
        d_on, d_off = ag.head_disagreement(on), ag.head_disagreement(off)
        # and each head fits where there is data: the spread there is small against the latent's scale
        err_on = float(torch.linalg.vector_norm(ag.head_outputs(on).mean(0) - torch.as_tensor(latent_of(on.numpy())), dim=-1).mean())  # fmt: skip
    assert float(d_off.median()) > 3 * float(d_on.median()), (float(d_on.median()), float(d_off.median()))
    assert float(d_on.mean()) < 0.5 and err_on < 0.5, (float(d_on.mean()), err_on)
    # the penalised cost prefers the known region: beta raises the cost off data more than on it
    pen = PETSHeadAgent(
        obs_space,
        act_space,
        PETSHeadConfig(**SMALL, **{**ROUND3, "head_ensemble": 5, "head_beta": 1.0}, head_inputs=4),
    )
    for a, b in zip(pen.heads, ag.heads, strict=True):
        a.load_state_dict(b.state_dict())
    z = torch.zeros(300, 4)
    with torch.no_grad():
        c0 = ag._cost(_goal_obs())
        c1 = pen._cost(_goal_obs())
        s_on, s_off = (torch.cat([q, torch.zeros(300, 4)], -1) for q in (on, off))
        torch.testing.assert_close(c1(s_on, z) - c0(s_on, z), d_on)
        torch.testing.assert_close(c1(s_off, z) - c0(s_off, z), d_off)


def test_one_head_and_beta_zero_reproduce_the_round_3_cost_exactly():
    obs_space, act_space = spaces()
    buf = filled_buffer()
    one = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**SMALL, **ROUND3, head_inputs=4), seed=2)
    explicit = PETSHeadAgent(
        obs_space, act_space, PETSHeadConfig(**SMALL, head_inputs=4, head_ensemble=1, head_beta=0.0,
                                             terminal_weight=0.0), seed=2)  # fmt: skip
    five = PETSHeadAgent(
        obs_space, act_space, PETSHeadConfig(**SMALL, **{**ROUND3, "head_ensemble": 5}, head_inputs=4), seed=2
    )
    for ag in (one, explicit, five):
        ag.fit_head(*ag.head_pairs(buf))
    q = torch.as_tensor(np.random.default_rng(1).uniform(-1, 1, (50, 4)), dtype=torch.float32)
    states, acts = torch.cat([q, torch.zeros(50, 4)], -1), torch.zeros(50, 4)
    goal = torch.as_tensor(latent_of(np.zeros(4)))
    with torch.no_grad():
        round3 = torch.linalg.vector_norm(one.head(q) - goal, dim=-1)  # round 3's formula
        assert torch.equal(one._cost(_goal_obs())(states, acts), round3)
        # K = 1, beta = 0 and no terminal weight, at the default head width: round 3's formula too
        want1 = torch.linalg.vector_norm(explicit.head(q) - goal, dim=-1)
        assert torch.equal(explicit._cost(_goal_obs())(states, acts), want1)
        # head 1 of an ensemble is the single head (same init, same minibatches): the ensemble adds heads
        assert torch.equal(five.head(q), one.head(q))
        out = five.head_outputs(q)
        assert not torch.equal(out[1], out[0])  # the others differ (init, bootstrap)
        want = torch.linalg.vector_norm(out - goal, dim=-1).mean(0)  # beta = 0: the mean distance
        torch.testing.assert_close(five._cost(_goal_obs())(states, acts), want)
    assert torch.equal(one.head_disagreement(q), torch.zeros(50))


def test_the_terminal_weight_scales_the_last_horizon_step_only():
    obs_space, act_space = spaces()
    base = PETSHeadAgent(obs_space, act_space, PETSHeadConfig(**SMALL, **ROUND3, head_inputs=4), seed=4)
    term = PETSHeadAgent(
        obs_space,
        act_space,
        PETSHeadConfig(**SMALL, **{**ROUND3, "terminal_weight": 2.0}, head_inputs=4),
        seed=4,
    )
    term.head.load_state_dict(base.head.state_dict())
    s, a = torch.rand(10, 8), torch.zeros(10, 4)
    c0, c1 = base._cost(_goal_obs()), term._cost(_goal_obs())
    H = SMALL["horizon"]
    with torch.no_grad():
        for t in range(2 * H):  # two evaluations of H steps each
            want = c0(s, a) * (3.0 if t % H == H - 1 else 1.0)
            torch.testing.assert_close(c1(s, a), want)
    # the planner's total with the terminal cost = the plain total + 2 x the last step's cost
    buf = filled_buffer(100)
    for ag in (base, term):
        ag.on_episode_end(buf)
    term.load_state_dict({**base.state_dict(), "config": term.state_dict()["config"]})
    obs = {**_goal_obs(), "observation": np.full(8, 0.2, np.float32)}
    acts = torch.zeros(3, H, 4).uniform_(-1, 1, generator=torch.Generator().manual_seed(0))
    s0 = torch.as_tensor(obs["observation"])
    state = base.gen.get_state()
    plain = base.evaluator(obs)(s0, acts)
    term.gen.set_state(state)
    with_t = term.evaluator(obs)(s0, acts)
    assert torch.all(with_t > plain)


def test_the_ensemble_state_round_trips():
    obs_space, act_space = spaces()
    cfg = {**SMALL, "head_inputs": 4, "head_steps": 20, "head_ensemble": 3, "head_beta": 0.5}
    ag = build_agent("pets-head", obs_space, act_space, cfg, seed=3)
    stats = ag.on_episode_end(filled_buffer(100))
    assert stats["head_spread"] > 0
    fresh = build_agent("pets-head", obs_space, act_space, cfg, seed=99)
    fresh.load_state_dict(ag.state_dict())
    obs = {**_goal_obs(), "observation": np.full(8, 0.3, np.float32)}
    np.testing.assert_array_equal(ag.act(obs, explore=False), fresh.act(obs, explore=False))
    single = build_agent("pets-head", obs_space, act_space, {**cfg, "head_ensemble": 1, "head_beta": 0.0})
    with pytest.raises(ValueError, match="head_ensemble=1: the state holds 3 head"):
        single.load_state_dict(ag.state_dict())


@pytest.mark.parametrize(
    ("cfg", "why"),
    [
        ({"head_ensemble": 0}, "head_ensemble=0: must be >= 1"),
        ({"head_ensemble": 1, "head_beta": 1.0}, r"head_beta=1.0: needs head_ensemble >= 2 \(got 1\)"),
        ({"head_ensemble": 3, "head_beta": -0.5}, "head_beta=-0.5: must be a finite number >= 0"),
        ({"head_ensemble": 3, "head_beta": float("nan")}, "head_beta=nan: must be a finite"),
        ({"terminal_weight": -1.0}, "terminal_weight=-1.0: must be a finite number >= 0"),
    ],
)
def test_bad_round_4_settings_are_named_in_one_line(cfg, why):
    with pytest.raises(ValueError, match=why) as e:
        PETSHeadConfig(**cfg)
    assert "\n" not in str(e.value)
