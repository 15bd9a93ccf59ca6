"""Uncertainty-triggered "I don't know" (idk_rule="heads"): the measure, the update, the export, learning."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
from teachbot.agents.idk_dqn.heads import HeadsQ, head_uncertainty, heads_sgd_step, idk_fires
from teachbot.agents.idk_dqn.network import IDK, QNet
from teachbot.config import ConfigError
from teachbot.embedded.export import export_agent, export_state
from teachbot.embedded.qpolicy import QPolicy
from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts
from teachbot.experiments.idk import probe_images, run_condition


def heads_agent(seed: int = 0, **kw) -> tuple[GraspGridEnv, IdkDQN]:
    env = GraspGridEnv(10, undecidable=True)
    cfg = IdkDQNConfig(idk_rule="heads", **kw)
    return env, IdkDQN(env.observation_space, env.action_space, cfg, seed=seed)


def train(ag: IdkDQN, env: GraspGridEnv, steps: int, seed: int = 0) -> list[float]:
    obs, _ = env.reset(seed=seed)
    losses = []
    for _ in range(steps):
        a = int(ag.act(obs, True))
        nobs, r, term, trunc, _ = env.step(a)
        ag.remember(obs, a, r, nobs, term)
        losses.append(ag.train_step().get("loss", np.nan))
        obs = nobs if not (term or trunc) else env.reset()[0]
    return losses


def test_the_measure_on_hand_built_heads():
    """3 heads x 8 outputs (the 8th, IDK, is ignored by the measure)."""
    agree_heads = np.array(
        [
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0],
            [0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0],
            [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0],
        ]
    )
    a, agree, spread = head_uncertainty(agree_heads, IDK)
    assert a == 1 and agree == 1.0
    assert spread == pytest.approx(np.sqrt(2.0 / 3.0))  # std of (1, 2, 3), ddof 0: sqrt(2/3) = 0.8165
    assert not idk_fires(agree, spread, 0.6, 0.0)  # the heads agree: act
    assert idk_fires(agree, spread, 0.6, 0.8)  # ... unless the spread threshold is below 0.8165
    assert not idk_fires(agree, spread, 0.6, 0.82)
    # two heads prefer action 0, one prefers 4 by far: the mean picks 4 (means 2/3, 0, .., 10/3)
    disagree = np.zeros((3, 8))
    disagree[0, 0] = disagree[1, 0] = 1.0
    disagree[2, 4] = 10.0
    a, agree, spread = head_uncertainty(disagree, IDK)
    assert a == 4 and agree == pytest.approx(1 / 3)
    assert spread == pytest.approx(np.std([0.0, 0.0, 10.0]))  # 4.714
    assert idk_fires(agree, spread, 0.6, 0.0)  # 1/3 < 0.6: "I don't know"
    assert not idk_fires(agree, spread, 0.3, 0.0)
    # batched: the same numbers row by row
    a_b, agree_b, _ = head_uncertainty(np.stack([agree_heads, disagree]), IDK)
    np.testing.assert_array_equal(a_b, [1, 4])
    np.testing.assert_allclose(agree_b, [1.0, 1 / 3])


def test_agent_says_idk_where_the_heads_disagree():
    env, ag = heads_agent(heads=3, idk_agree=0.6)
    obs, _ = env.reset(seed=0)
    ag.q.W[2][:] = 0.0  # Q_k(s, .) = head k's output bias, whatever s
    ag.q.b[2][:] = np.zeros(24, np.float32)
    ag.q.b[2][[1, 9, 17]] = [1.0, 2.0, 3.0]  # every head: action 1
    assert ag.decide(obs, True) == (1, "greedy") and ag.decide(obs, False) == (1, "greedy")
    ag.q.b[2][:] = 0.0
    ag.q.b[2][[0, 8, 20]] = [1.0, 1.0, 10.0]  # heads 0, 1: action 0; head 2: action 4
    acts = [ag.decide(obs, True) for _ in range(700)]
    assert {why for _, why in acts} == {"idk"}
    counts = np.bincount([a for a, _ in acts], minlength=7)
    assert counts.size == 7 and counts.min() > 50  # a uniformly random real action (100 expected)
    assert ag.idk_images(obs[None]).tolist() == [True]


def test_numpy_heads_step_equals_torch_autograd():
    rng = np.random.default_rng(5)
    for td_clip, mask_p in ((0.0, 1.0), (0.0, 0.5), (0.5, 0.5)):
        net = HeadsQ(100, 40, 8, n_heads=4, rng=np.random.default_rng(1))
        net.b[2][:] = rng.normal(0, 3, 32).astype(np.float32)  # targets and errors of both signs
        tq = QNet(100, 40, 32)
        tq.load_state_dict(net.torch_state())
        B = 30
        obs = rng.random((B, 100)).astype(np.float32)
        nxt = rng.random((B, 100)).astype(np.float32)
        act = rng.integers(0, 7, B)
        rew = rng.choice([-1.0, 1.0], B).astype(np.float32)
        term = (rew > 0).astype(np.float32)
        mask = rng.random((B, 4)) < mask_p
        y_range = (-20.0, 1.0)
        loss_np = net.sgd_step(obs, act, rew, nxt, term, 0.95, 7, 0.3, "keras", td_clip, y_range, mask)
        opt = torch.optim.SGD(tq.parameters(), lr=0.3)
        t = torch.from_numpy
        loss_t = heads_sgd_step(
            tq, opt, 4, t(obs), t(act), t(rew), t(nxt), t(term), t(mask.astype(np.float32)), 0.95, 7,
            "keras", td_clip, y_range,
        )  # fmt: skip
        assert loss_np == pytest.approx(loss_t, rel=1e-5)
        for k, (key, w) in enumerate((f"l{i}.weight", net.W[i - 1]) for i in (1, 2, 3)):
            np.testing.assert_allclose(w.T, tq.state_dict()[key].numpy(), atol=1e-6, err_msg=f"{key} {k}")


def test_a_masked_out_head_does_not_move():
    net = HeadsQ(100, 40, 8, n_heads=3, rng=np.random.default_rng(2))
    before = net.W[2].copy()
    rng = np.random.default_rng(0)
    obs = rng.random((30, 100)).astype(np.float32)
    mask = np.zeros((30, 3), bool)
    mask[:, 1] = True  # only head 1 trains
    net.sgd_step(obs, rng.integers(0, 7, 30), -np.ones(30, np.float32), obs, np.zeros(30, np.float32),
                 0.95, 7, 0.3, mask=mask)  # fmt: skip
    np.testing.assert_array_equal(net.W[2][:, :8], before[:, :8])
    np.testing.assert_array_equal(net.W[2][:, 16:], before[:, 16:])
    assert not np.array_equal(net.W[2][:, 8:16], before[:, 8:16])


def test_two_runs_with_one_seed_are_identical_and_another_seed_differs():
    def run(seed: int) -> tuple[list[float], np.ndarray]:
        env, ag = heads_agent(seed=seed, head_p=0.5)
        losses = train(ag, env, 300, seed=seed)
        return losses, ag.q.W[2].copy()

    l1, w1 = run(3)
    l2, w2 = run(3)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(w1, w2)
    assert not np.array_equal(w1, run(4)[1])


def test_checkpoint_round_trip_and_export_act_like_the_torch_agent(tmp_path):
    env, ag = heads_agent(heads=5)
    train(ag, env, 600)
    state = ag.state_dict()
    _, ag2 = heads_agent(heads=5, seed=9)
    ag2.load_state_dict(state)
    x = probe_images(10)
    np.testing.assert_array_equal(ag2.q.forward(x), ag.q.forward(x))
    np.testing.assert_array_equal(ag2.r_mask[: ag.r_size], ag.r_mask[: ag.r_size])
    # the torch agent: the checkpoint's weights in QNet, the same rule on its outputs
    net = QNet(100, 40, 5 * 8)
    net.load_state_dict(state["q"])
    with torch.no_grad():
        qt = net(torch.from_numpy(x)).numpy().reshape(len(x), 5, 8)
    a_t, agree_t, spread_t = head_uncertainty(qt, IDK)
    want = np.where(idk_fires(agree_t, spread_t, 0.6, 0.0), IDK, a_t)
    pol = QPolicy.load(str(export_state(state, tmp_path / "h32.npz", dtype="float32")))
    assert pol.heads == 5 and pol.n_actions == 8 and pol.idk_agree == 0.6
    np.testing.assert_array_equal([pol.greedy(xi) for xi in x], want)
    assert (want == IDK).any() and (want != IDK).any()  # both paths are exercised
    # float16 (the shipped precision): fits 20 KB, agrees except at near-ties of the mean
    p16 = export_agent(ag, tmp_path / "h16.npz")
    assert p16.stat().st_size <= 20 * 1024
    pol16 = QPolicy.load(str(p16))
    assert np.mean([pol16.greedy(xi) == w for xi, w in zip(x, want)]) >= 0.9


def test_bad_values_name_the_field():
    with pytest.raises(ConfigError, match="idk_rule='bogus'"):
        IdkDQNConfig(idk_rule="bogus")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="mode='nope'"):
        IdkDQNConfig(mode="nope")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="heads=1"):
        IdkDQNConfig(idk_rule="heads", heads=1)
    with pytest.raises(ConfigError, match="idk_agree=1.5"):
        IdkDQNConfig(idk_rule="heads", idk_agree=1.5)
    with pytest.raises(ConfigError, match="idk_rule='heads'.*needs mode=idk, not egreedy"):
        IdkDQNConfig(mode="egreedy", idk_rule="heads")
    with pytest.raises(ConfigError, match="head_p=0"):
        IdkDQNConfig(idk_rule="heads", head_p=0)


def test_the_value_rule_is_unchanged_by_the_new_fields():
    """The default rule draws nothing extra: the same seed gives the same run as before the heads rule."""
    env = GraspGridEnv(10)
    a = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(), seed=1)
    b = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(heads=7, head_p=0.3), seed=1)
    assert a.n_heads == b.n_heads == 1 and a.q.W[2].shape == (40, 8)
    np.testing.assert_array_equal(train(a, env, 200, 1), train(b, env, 200, 1))


def test_heads_rule_learns_the_undecidable_grid():
    """60 epochs of the undecidable grid 10 at development seed 101. A uniformly random policy
    succeeds in 5.8 % of these attempts (docs/guides/idk.md); this run succeeded in 0.95 of its last 20
    epochs when written, so >= 0.5 fails only if the heads rule stops learning."""
    t0 = time.process_time()
    cfg = IdkDQNConfig(idk_rule="heads")
    r, ag = run_condition(10, True, edge_starts(10, 60, 101), cfg, 101)
    assert r["success"][-20:].mean() >= 0.5
    assert r["idk"].sum() > 0  # it did say "I don't know"
    assert 0 < ag.idk_images(probe_images(10)).mean() < 1  # ... in some images, not all
    assert time.process_time() - t0 < 30


def test_the_experiment_runs_the_heads_condition(tmp_path):
    from teachbot.experiments.idk import IdkUndecidable

    exp = IdkUndecidable(epochs="6", conditions="idk-heads,egreedy-1.0")
    assert exp.comparisons == (("idk-heads", "egreedy-1.0"),)
    res = exp.run_seed(2, tmp_path, quick=True)
    sc = res.scalars["idk-heads"]
    assert sc["eps_random_per_epoch"] == 0.0 and sc["idk_per_epoch"] > 0
    assert 0.0 <= sc["idk_state_frac"] <= 1.0


def test_softmax_mode_draws_boltzmann_over_the_real_actions():
    """Q = (0, ln 2, ln 4, -inf-ish, ...) at temperature 1: P = 1/7, 2/7, 4/7 for actions 0, 1, 2."""
    env = GraspGridEnv(10)
    ag = IdkDQN(
        env.observation_space, env.action_space, IdkDQNConfig(mode="softmax", temperature=1.0), seed=0
    )
    obs, _ = env.reset(seed=0)
    ag.q.W[2][:] = 0.0
    ag.q.b[2][:] = np.array([0.0, np.log(2), np.log(4), -50, -50, -50, -50, 100.0], np.float32)
    acts = np.array([int(ag.act(obs, explore=True)) for _ in range(7000)])
    freq = np.bincount(acts, minlength=7) / 7000
    np.testing.assert_allclose(freq[:3], [1 / 7, 2 / 7, 4 / 7], atol=0.03)  # binomial sd <= 0.006
    assert freq[3:].sum() == 0  # never IDK (100) nor the -50 actions (P ~ 1e-22)
    assert ag.counts["eps_random"] == int((acts != 2).sum())
    assert ag.decide(obs, explore=False) == (2, "greedy")
