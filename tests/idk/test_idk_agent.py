"""The IDK Q-learner (seed 003 §V): IDK -> a random other action, revelation, the update maths."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig, LatestSampler
from teachbot.agents.idk_dqn.network import IDK, NumpyQ, sgd_step
from teachbot.buffers import Batch, ReplayBuffer
from teachbot.envs.grasp_grid import GraspGridEnv
from teachbot.train import Trainer


def make(mode: str = "idk", seed: int = 0, **kw) -> tuple[GraspGridEnv, IdkDQN]:
    env = GraspGridEnv(10)
    return env, IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(mode=mode, **kw), seed=seed)


def test_network_shape_is_the_papers():
    _, ag = make()
    assert [w.shape for w in ag.q.W] == [(100, 40), (40, 40), (40, 8)]
    assert ag.q.to_torch()(torch.zeros(1, 100)).shape == (1, 8)


def test_idk_maps_to_a_uniform_random_non_idk_action():
    env, ag = make(revelation=1.0)
    ag.q.b[2][IDK] = 1e6  # IDK has the highest value in every state
    obs, _ = env.reset(seed=0)
    acts = np.array([int(ag.act(obs, explore=True)) for _ in range(7000)])
    assert acts.max() < IDK and acts.min() >= 0
    counts = np.bincount(acts, minlength=7)
    # uniform over 7: 1000 expected each, binomial sd ~29; 5 sd = 145
    assert np.all(np.abs(counts - 1000) < 145), counts
    assert ag.counts["idk"] == 7000 and ag.counts["eps_random"] == 0


def idk_steps(ag: IdkDQN, env: GraspGridEnv, n: int) -> tuple[list[int], list[int]]:
    """Store ``n`` steps of an agent that always says IDK; (storage-time labels, executed actions)."""
    obs, _ = env.reset(seed=0)
    stored, executed = [], []
    for _ in range(n):
        a = int(ag.act(obs, explore=True))
        nobs, r, term, trunc, _ = env.step(a)
        stored.append(ag.remember(obs, a, r, nobs, term))
        executed.append(a)
        obs = nobs if not (term or trunc) else env.reset()[0]
    return stored, executed


@pytest.mark.parametrize("rho", [0.0, 0.3, 1.0])
def test_revelation_at_storage_replays_what_it_claims(rho):
    env, ag = make(revelation=rho, seed=1, reveal_at="store")
    ag.q.b[2][IDK] = 1e6
    stored, executed = idk_steps(ag, env, 1000)
    stored_a, executed_a = np.array(stored), np.array(executed)
    revealed = stored_a != IDK
    np.testing.assert_array_equal(stored_a[revealed], executed_a[revealed])  # revealed = the executed action
    np.testing.assert_array_equal(ag.r_act[:1000], executed_a)  # the replay keeps the executed action
    assert ag.r_idk[:1000].all()  # ... and that it was an IDK step
    idx = np.arange(1000)
    np.testing.assert_array_equal(ag.replay_labels(idx), stored_a)  # every replay: the one draw
    np.testing.assert_array_equal(ag.replay_labels(idx), stored_a)
    frac = revealed.mean()
    if rho in (0.0, 1.0):
        assert frac == rho
    else:  # binomial(1000, 0.3): sd 0.0145; 5 sd
        assert abs(frac - rho) < 0.073


@pytest.mark.parametrize("rho", [0.0, 0.3, 1.0])
def test_revelation_at_replay_draws_again_each_time(rho):
    """reveal_at=replay (default): an IDK step is replayed as its executed action with probability rho
    and as IDK otherwise, drawn anew on every replay; a greedy step is always its own action."""
    env, ag = make(revelation=rho, seed=2)
    assert ag.cfg.reveal_at == "replay"
    ag.q.b[2][IDK] = 1e6
    _, executed = idk_steps(ag, env, 200)
    ag.q.b[2][IDK] = -1e6  # now every step is greedy
    idk_steps(ag, env, 100)
    assert ag.r_idk[:200].all() and not ag.r_idk[200:300].any()
    idx = np.tile(np.arange(300), 40)
    labels = ag.replay_labels(idx).reshape(40, 300)
    np.testing.assert_array_equal(labels[:, 200:], np.broadcast_to(ag.r_act[200:300], (40, 100)))
    revealed = labels[:, :200] != IDK
    assert np.all(labels[:, :200][revealed] == np.broadcast_to(executed, (40, 200))[revealed])
    if rho in (0.0, 1.0):
        assert revealed.mean() == rho
    else:  # 8,000 draws: sd 0.0051; 5 sd. Some steps must be replayed both ways (a fresh draw each time)
        assert abs(revealed.mean() - rho) < 0.026
        assert np.any(revealed.any(0) & ~revealed.all(0))


def test_the_default_idk_rule_fires_within_half_a_unit_of_the_best_action():
    """Default: IDK wins when Q(s, IDK) >= max_a Q(s, a) - 0.5, i.e. where the network cannot tell
    its best action from a random one. Hand-computed: the best action is 2 with Q = -19.0, so IDK
    wins for Q(s, IDK) >= -19.5 and loses below."""
    env, ag = make()
    assert ag.cfg.idk_margin == 0.5
    obs, _ = env.reset(seed=0)
    ag.q.W[2][:] = 0.0  # Q(s, .) = the output bias, whatever s
    ag.q.b[2][:] = np.array([-20.0, -19.9, -19.0, -20.0, -20.0, -20.0, -20.0, -19.5], np.float32)
    assert ag.decide(obs, True)[1] == "idk"  # -19.5 >= -19.0 - 0.5: exactly on the margin
    assert ag.decide(obs, False)[1] == "idk"  # evaluation (no exploration) uses the same rule
    ag.q.b[2][IDK] = -19.25
    assert ag.decide(obs, True)[1] == "idk"  # below the best action, within the margin
    ag.q.b[2][IDK] = -19.51
    assert ag.decide(obs, True) == (2, "greedy")  # 0.51 below the best: the best action
    # the collapsed network of a run that never reached the goal: every value on the floor -20,
    # spread by noise (0.12); the default explores there (IDK at every such image)
    ag.q.b[2][:] = np.array([-19.9, -19.95, -19.88, -20.0, -19.93, -19.97, -19.91, -19.99], np.float32)
    assert ag.decide(obs, True)[1] == "idk"


def test_the_papers_strict_argmax_is_idk_margin_0():
    """§V-B2: IDK is executed iff it has more value than all other actions (a tie: the action)."""
    env, ag = make(idk_margin=0.0)
    obs, _ = env.reset(seed=0)
    ag.q.W[2][:] = 0.0
    ag.q.b[2][:] = np.array([0, 0, 0.5, 0, 0, 0, 0, 0.5], np.float32)
    assert ag.decide(obs, True) == (2, "greedy")  # a tie goes to the action
    ag.q.b[2][IDK] = 0.501
    assert ag.decide(obs, True)[1] == "idk"
    ag.q.b[2][IDK] = 0.2
    assert ag.decide(obs, True) == (2, "greedy")
    # the same collapsed floor as above: the strict rule follows the noise (action 2, -19.88)
    ag.q.b[2][:] = np.array([-19.9, -19.95, -19.88, -20.0, -19.93, -19.97, -19.91, -19.99], np.float32)
    assert ag.decide(obs, True) == (2, "greedy")


def test_a_greedy_step_is_stored_as_taken_and_a_foreign_action_as_given():
    env, ag = make()
    ag.q.b[2][IDK] = -1e6
    obs, _ = env.reset(seed=0)
    a = int(ag.act(obs, True))
    nobs, r, term, _, _ = env.step(a)
    assert ag.remember(obs, a, r, nobs, term) == a and not ag.r_idk[0]
    assert ag.remember(nobs, 7, -1.0, nobs, False) == 7  # e.g. a Trainer warm-up IDK: stored as sent
    assert ag.replay_labels(np.array([1]))[0] == IDK
    _, eg = make("egreedy")
    assert eg.remember(nobs, 7, -1.0, nobs, False) == -1 and eg.r_size == 0  # the control never trains IDK


def test_egreedy_never_chooses_idk_and_follows_the_schedule():
    env, ag = make("egreedy", eps_start=1.0, eps_decay=0.05)
    ag.q.b[2][IDK] = 1e6
    obs, _ = env.reset(seed=0)
    assert all(int(ag.act(obs, True)) < IDK for _ in range(300))
    assert int(ag.act(obs, explore=False)) < IDK
    eps = []
    for _ in range(25):
        eps.append(ag.on_episode_end()["epsilon"])
    assert (
        eps[0] == 1.0 and eps[9] == 1.0 and eps[10] == pytest.approx(0.95) and eps[20] == pytest.approx(0.9)
    )
    _, slow = make("egreedy", eps_start=0.5, eps_decay=0.01)
    slow.epoch = 490
    assert slow.epsilon == pytest.approx(0.01)
    slow.epoch = 500
    assert slow.epsilon == 0.0


@pytest.mark.parametrize("clips", [(0.0, None), (1.0, None), (0.0, (-2.0, 1.0)), (0.5, (-20.0, 1.0))])
@pytest.mark.parametrize("kind", ["keras", "action"])
@pytest.mark.parametrize("n_greedy", [7, 8])
def test_numpy_sgd_step_equals_torch_autograd(kind, n_greedy, clips):
    td_clip, y_range = clips
    rng = np.random.default_rng(5)
    nq = NumpyQ(100, rng=np.random.default_rng(1))
    tq = nq.to_torch()
    opt = torch.optim.SGD(tq.parameters(), lr=0.3)
    o, n = rng.random((30, 100), dtype=np.float32), rng.random((30, 100), dtype=np.float32)
    a, r = rng.integers(0, 8, 30), rng.choice([-1.0, 1.0], 30).astype(np.float32)
    t = (rng.random(30) < 0.3).astype(np.float32)
    for _ in range(3):
        ln = nq.sgd_step(o, a, r, n, t, 0.95, n_greedy, 0.3, kind, td_clip, y_range)
        lt = sgd_step(
            tq, opt, *map(torch.from_numpy, (o, a, r, n, t)), 0.95, n_greedy, kind, td_clip, y_range
        )
        assert ln == pytest.approx(lt, rel=1e-5)
    for k, v in tq.state_dict().items():
        np.testing.assert_allclose(nq.torch_state()[k].numpy(), v.numpy(), atol=1e-6)


def test_keras_loss_by_hand():
    """One sample: target vector = prediction except y at the action, MSE over the 8 outputs."""
    nq = NumpyQ(4, hidden=3, rng=np.random.default_rng(0))
    x = np.array([[1.0, 0.0, 0.5, 0.0]], np.float32)
    q = nq.forward(x)[0]
    y = -1.0 + 0.9 * nq.forward(x)[0].max()
    loss = nq.sgd_step(
        x, np.array([2]), np.array([-1.0], np.float32), x, np.zeros(1, np.float32), 0.9, 8, 0.0
    )
    assert loss == pytest.approx((q[2] - y) ** 2 / 8, rel=1e-5)


def test_target_clip_and_td_clip_by_hand():
    """y is clipped into the return range; a TD error beyond c is linear (gradient clipped to c)."""
    nq = NumpyQ(4, hidden=3, rng=np.random.default_rng(0))
    nq.b[2][:] = 100.0  # next-state values far above any return: y = -1 + 0.9 * ~100 -> clipped to 1
    x = np.array([[1.0, 0.0, 0.5, 0.0]], np.float32)
    q = float(nq.forward(x)[0, 2])
    args = (x, np.array([2]), np.array([-1.0], np.float32), x, np.zeros(1, np.float32), 0.9, 8, 0.0)
    loss = nq.sgd_step(*args, "keras", 0.0, (-10.0, 1.0))
    assert loss == pytest.approx((q - 1.0) ** 2 / 8, rel=1e-5)
    err = q - 1.0  # ~99: beyond c = 2, 2 * Huber_2(err) = 2 * 2 * (|err| - 1)
    assert nq.sgd_step(*args, "keras", 2.0, (-10.0, 1.0)) == pytest.approx(4 * (abs(err) - 1) / 8, rel=1e-5)
    with pytest.raises(ValueError):
        IdkDQNConfig(td_clip=-1.0)


def test_trainer_runs_idk_dqn_and_its_replay_holds_the_agents_labels(tmp_path):
    t = Trainer(
        "grasp-grid",
        "idk-dqn",
        tmp_path / "run",
        {
            "steps": 400,
            "learning_starts": 0,
            "batch_size": 30,
            "buffer_size": 1000,
            "eval_every": 0,
            "eval_episodes": 2,
            "progress": False,
            "agent.revelation": "0.5",
        },
    )
    assert isinstance(t.sampler, LatestSampler)
    t.train()
    ag = t.agent
    assert ag.r_size == 400  # every executed step reached the agent's replay exactly once
    buf_acts = t.buffer.action[:400]
    assert (buf_acts == IDK).sum() == 0  # the Trainer's buffer records the executed actions
    np.testing.assert_array_equal(ag.r_act[:400], buf_acts)  # so does the agent's replay ...
    assert ag.r_idk[:400].sum() == ag.total_idk + ag.counts["idk"] > 0  # ... plus which were IDK steps


def test_latest_sampler_gives_each_transition_once():
    env = GraspGridEnv(10)
    buf = ReplayBuffer(10, env.observation_space, env.action_space)
    s = LatestSampler()
    o = np.zeros(100, np.float32)
    buf.add(o, 3, -1.0, o, False, False)
    b = s.sample(buf, 30, np.random.default_rng(0))
    assert b.action.tolist() == [3]
    assert len(s.sample(buf, 30, np.random.default_rng(0)).action) == 0
    buf.add(o, 5, -1.0, o, True, False)
    assert s.sample(buf, 30, np.random.default_rng(0)).action.tolist() == [5]


def test_state_dict_round_trip_and_seeded_determinism():
    import io

    env, a1 = make(seed=3)
    _, a2 = make(seed=3)
    obs, _ = env.reset(seed=4)
    for _ in range(60):
        x1, x2 = int(a1.act(obs, True)), int(a2.act(obs, True))
        assert x1 == x2
        nobs, r, term, trunc, _ = env.step(x1)
        b = Batch(obs[None], np.array([x1]), np.array([r], np.float32), nobs[None], np.array([float(term)]))
        assert a1.update(b) == a2.update(b)
        obs = nobs if not (term or trunc) else env.reset()[0]
    buf = io.BytesIO()
    torch.save(a1.state_dict(), buf)
    buf.seek(0)
    fresh = build_agent("idk-dqn", env.observation_space, env.action_space, {}, seed=99)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    for _ in range(20):
        assert int(fresh.act(obs, False)) == int(a1.act(obs, False))
    np.testing.assert_array_equal(fresh.r_obs[: fresh.r_size], a1.r_obs[: a1.r_size])
