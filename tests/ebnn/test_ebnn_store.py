"""Action models (early stopping beats the do-nothing model), the lifelong store round trip, agent state."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig, QLambdaAgent, QLambdaConfig
from teachbot.agents.ebnn.explore import collect_exploration
from teachbot.agents.ebnn.models import ModelStore, train_action_models
from teachbot.envs.nav.marker import NavMarkerEnv
from teachbot.io import CheckpointError

torch.set_num_threads(1)  # tiny nets; threads only contend on the shared 2-core machine


@pytest.fixture(scope="module")
def small_models():
    d = collect_exploration(700, room="A", seed=1)
    m = train_action_models(
        d["obs"], d["action"], d["reward"], d["next_obs"], 7, seed=0, max_epochs=400, patience=50
    )
    return d, m


def test_exploration_data_is_spread_over_the_seven_actions():
    d = collect_exploration(1400, seed=0)
    counts = np.bincount(d["action"], minlength=7)
    assert d["obs"].shape == (1400, 46) and counts.min() > 150  # ~200 each (random actions)
    assert set(np.unique(d["reward"])) <= {-100.0, 0.0, 100.0}


def test_models_beat_the_identity_prediction_on_held_out_data(small_models):
    _, m = small_models
    fresh = collect_exploration(500, room="A", seed=99)  # data the models never saw
    s, a, sn = (torch.as_tensor(fresh[k]) for k in ("obs", "action", "next_obs"))
    model_rmse = float(m.rms_error(s.float(), a.long(), sn.float()).mean())
    identity_rmse = float(((sn - s) ** 2).mean(-1).sqrt().mean())  # "nothing changes"
    assert model_rmse < 0.7 * identity_rmse
    assert 0 < m.val_rmse < identity_rmse


def test_store_round_trip_keeps_predictions_and_provenance(small_models, tmp_path):
    d, m = small_models
    store = ModelStore(tmp_path / "store")
    path = store.save("roomA", m, {"room": "A", "marker": "moving", "examples": 700})
    # weights-only: loadable without running code
    raw = torch.load(path, weights_only=True)
    assert raw["meta"]["trained_on"]["room"] == "A"
    back = store.load("roomA")
    s = torch.as_tensor(d["obs"][:50])
    a = torch.as_tensor(d["action"][:50]).long()
    for x, y in zip(m.predict(s, a), back.predict(s, a)):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    assert back.val_rmse == m.val_rmse and back.meta["trained_on"]["examples"] == 700
    assert store.names() == ["roomA"]
    assert not any(p.requires_grad for p in back.net.parameters())  # frozen during control learning


def test_store_refuses_corrupt_files(tmp_path):
    store = ModelStore(tmp_path)
    store.path("bad").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError):
        store.load("bad")
    torch.save({"weights": {}, "meta": {"format": 99}}, store.path("old"))
    with pytest.raises(CheckpointError):
        store.load("old")


def _episode(env, agent, seed):
    o, _ = env.reset(seed=seed)
    obs_l, A, R, N = [], [], [], []
    while True:
        a = int(agent.act(o, explore=True))
        no, r, te, tr, _ = env.step(a)
        obs_l.append(o), A.append(a), R.append(r), N.append(no)
        o = no
        if te or tr:
            return np.array(obs_l), np.array(A), np.array(R), np.array(N), te


@pytest.mark.parametrize(
    "cls,cfg", [(QLambdaAgent, QLambdaConfig(fit_steps=5)), (EBNNAgent, EBNNConfig(fit_steps=5))]
)
def test_agent_state_round_trip_and_seeded_determinism(small_models, cls, cfg):
    _, m = small_models
    env = NavMarkerEnv()
    runs = []
    for _ in range(2):
        ag = cls(env.observation_space, env.action_space, cfg, seed=3, models=m)
        stats = [ag.add_episode(*_episode(env, ag, 100 + k)) for k in range(3)]
        runs.append((ag, stats))
    assert runs[0][1] == runs[1][1]  # same seed: identical losses
    ag = runs[0][0]
    if cls is EBNNAgent:
        assert runs[0][1][-1]["loss_slope"] > 0 and 0 < runs[0][1][-1]["lob_alpha_mean"] <= 1
    buf = io.BytesIO()
    torch.save(ag.state_dict(), buf)
    buf.seek(0)
    fresh = cls(env.observation_space, env.action_space, cfg, seed=7)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    obs = collect_exploration(64, seed=5)["obs"]
    np.testing.assert_array_equal(ag.q_values(obs), fresh.q_values(obs))
    assert fresh.replay() == ag.replay()  # memory (and, for EBNN, the models) came along
