"""The action models' two output forms: the Jacobians EBNN uses against finite differences, LOB* on a
hand-computed explanation, the forms' training and storage."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.ebnn import core
from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig
from teachbot.agents.ebnn.models import MODEL_FORMS, ActionModels, ModelStore, train_action_models
from teachbot.agents.ebnn.nets import PerActionMLP

torch.set_num_threads(1)  # tiny nets; threads only contend on the shared 2-core machine


@pytest.fixture
def f64():
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


@pytest.mark.parametrize("form", MODEL_FORMS)
def test_model_jacobians_equal_central_differences_of_the_prediction(f64, form):
    # the Jacobian EBNN chains (core.model_jacobians) against central differences of what the
    # models predict (ActionModels.predict: s' and the reward), step 1e-6 in float64;
    # the truncation error is O(eps² · third derivative) ~ 1e-12 and rounding ~ 1e-10, so
    # rtol 1e-6 and atol 1e-8 leave three orders of margin
    g = torch.Generator().manual_seed(5)
    D, A, B = 7, 3, 6
    net = PerActionMLP(A, D, 5, D + 1, g)
    with torch.no_grad():
        net.w1.mul_(2.0)  # tanh well away from linear: the Jacobian varies with s
    m = ActionModels(net, 0.1, form=form)
    s = torch.rand(B, D, generator=g)
    a = torch.randint(0, A, (B,), generator=g)
    jac, gr = core.model_jacobians(net, s, a, form)
    eps = 1e-6
    for j in range(D):
        e = torch.zeros(D)
        e[j] = eps
        (hi_s, hi_r), (lo_s, lo_r) = m.predict(s + e, a), m.predict(s - e, a)
        torch.testing.assert_close(jac[:, :, j], (hi_s - lo_s) / (2 * eps), rtol=1e-6, atol=1e-8)
        torch.testing.assert_close(gr[:, j], (hi_r - lo_r) / (2 * eps), rtol=1e-6, atol=1e-8)
    # the two forms differ by exactly the identity
    other = "residual" if form == "direct" else "direct"
    sign = 1.0 if form == "residual" else -1.0
    torch.testing.assert_close(jac - sign * torch.eye(D), core.model_jacobians(net, s, a, other)[0])


def test_lob_weights_of_a_hand_computed_three_step_explanation():
    # models whose predictions are constants (W1 = W2 = 0, so h = 0 and the output is b2), direct
    # form: action 0 predicts s' = (0.5, 0.5), action 1 predicts (0.2, 0.0)
    net = PerActionMLP(2, 2, 3, 3, torch.Generator().manual_seed(0))
    with torch.no_grad():
        net.w1.zero_()
        net.w2.zero_()
        net.b2.copy_(torch.tensor([[0.5, 0.5, 0.0], [0.2, 0.0, 0.0]]))
    for p in net.parameters():
        p.requires_grad_(False)
    import gymnasium as gym

    agent = EBNNAgent(
        gym.spaces.Box(0.0, 1.0, (2,)),
        gym.spaces.Discrete(2),
        EBNNConfig(delta_max=0.5, sweeps=1, fit_steps=1),
        0,
        models=ActionModels(net, 0.1, form="direct"),
    )
    obs = np.array([[0.0, 0.0], [0.5, 0.3], [0.2, 0.4]], np.float32)
    nxt = np.array([[0.5, 0.3], [0.2, 0.4], [0.9, 0.9]], np.float32)
    act = np.array([0, 1, 0])
    stats = agent.add_episode(obs, act, np.array([0.0, 0.0, 100.0]), nxt, True)
    # δ_t = RMS(prediction - observed s_{t+1}):
    #   t=1: (0.5, 0.5) vs (0.5, 0.3): sqrt((0 + 0.04) / 2) = sqrt(0.02)
    #   t=2: (0.2, 0.0) vs (0.2, 0.4): sqrt((0 + 0.16) / 2) = sqrt(0.08)
    #   t=3: (0.5, 0.5) vs (0.9, 0.9): sqrt((0.16 + 0.16) / 2) = 0.4
    d1, d2, d3 = 0.02**0.5, 0.08**0.5, 0.4
    torch.testing.assert_close(agent.episodes[0]["delta"], torch.tensor([d1, d2, d3]))
    # α_t = Π_{τ=t}^{T-1} (1 - δ_τ/δ_max), T = 3, δ_max = 0.5
    a3, a2 = 1.0, 1 - d2 / 0.5
    a1 = (1 - d1 / 0.5) * a2
    alpha = core.lob_weights(
        agent.episodes[0]["delta"][None], torch.ones(1, 3, dtype=torch.bool), torch.tensor([3]), 0.5
    )[0]
    torch.testing.assert_close(alpha, torch.tensor([a1, a2, a3]))  # 0.24, 0.4343, 1.0
    assert abs(stats["lob_alpha_mean"] - (a1 + a2 + a3) / 3) < 1e-6
    # delta_max = -1: the largest memorised δ (0.4 here), so the worst step's factor is exactly 0
    agent2 = EBNNAgent(
        gym.spaces.Box(0.0, 1.0, (2,)),
        gym.spaces.Discrete(2),
        EBNNConfig(delta_max=-1, sweeps=1, fit_steps=1, lob_final=True),
        0,
        models=ActionModels(net, 0.1, form="direct"),
    )
    stats2 = agent2.add_episode(obs, act, np.array([0.0, 0.0, 100.0]), nxt, True)
    assert agent2.delta_max == pytest.approx(0.4)
    assert stats2["lob_alpha_mean"] == pytest.approx(0.0)  # every product holds the factor of t=3


def test_fit_q_weights_each_transitions_slope_error_by_its_alpha():
    # E_slope = mean_t α_t |∂Q/∂s(s_t, a_t) - g_t / 100|², before the first step, by hand
    g = torch.Generator().manual_seed(4)
    q = PerActionMLP(2, 3, 4, 1, g)
    s = torch.rand(3, 3, generator=g)
    a = torch.tensor([0, 1, 0])
    slope = torch.tensor([[10.0, 0.0, -5.0], [0.0, 20.0, 0.0], [3.0, 3.0, 3.0]])
    alpha = torch.tensor([0.24, 0.5, 1.0])
    with torch.no_grad():
        gx = q.taken_with_input_grad(s, a)[1]
    expect = float((alpha * ((gx - slope / core.Q_SCALE) ** 2).sum(-1)).mean())
    opt = torch.optim.SGD(q.parameters(), lr=0.0)
    out = core.fit_q(q, opt, s, a, torch.zeros(3), slope, alpha, slope_gain=2.0, steps=1)
    assert out["loss_slope"] == pytest.approx(expect, rel=1e-6)


def _toy_data(n: int = 600, seed: int = 0) -> tuple[np.ndarray, ...]:
    """s' = 0.8 s + 0.1 + noise for action 0, s' = roll(s) for action 1; reward = 100 · s_0 > 0.9."""
    rng = np.random.default_rng(seed)
    s = rng.random((n, 6)).astype(np.float32)
    a = rng.integers(0, 2, n)
    nxt = np.where(a[:, None] == 0, 0.8 * s + 0.1, np.roll(s, 1, 1)) + 0.01 * rng.standard_normal((n, 6))
    return s, a, (100.0 * (s[:, 0] > 0.9)).astype(np.float32), nxt.astype(np.float32)


@pytest.mark.parametrize("form", MODEL_FORMS)
def test_both_forms_fit_and_keep_their_form_through_the_store(form, tmp_path):
    s, a, r, nxt = _toy_data()
    m = train_action_models(s, a, r, nxt, 2, hidden=8, seed=0, max_epochs=600, patience=60, form=form)
    assert m.form == form and m.meta["form"] == form
    identity = float(np.sqrt(((nxt - s) ** 2).mean(-1)).mean())
    assert m.val_rmse < 0.5 * identity
    pred, _ = m.predict(torch.as_tensor(s[:20]), torch.as_tensor(a[:20]))
    raw = m.net.taken(torch.as_tensor(s[:20]), torch.as_tensor(a[:20]))[:, :-1]
    torch.testing.assert_close(pred, raw if form == "direct" else torch.as_tensor(s[:20]) + raw)
    store = ModelStore(tmp_path)
    store.save("toy", m, {"room": "toy"})
    back = store.load("toy")
    assert back.form == form
    torch.testing.assert_close(back.predict(torch.as_tensor(s[:5]), torch.as_tensor(a[:5]))[0], pred[:5])


def test_store_entries_without_a_form_are_residual_and_bad_forms_are_refused(tmp_path):
    net = PerActionMLP(2, 3, 4, 4, torch.Generator().manual_seed(0))
    store = ModelStore(tmp_path)
    path = store.save("old", ActionModels(net, 0.1), {"room": "A"})
    ck = torch.load(path, weights_only=True)
    del ck["meta"]["form"]  # what an entry written before the option holds
    torch.save(ck, path)
    assert store.load("old").form == "residual"
    with pytest.raises(ValueError, match="form"):
        ActionModels(net, 0.1, form="delta")
    with pytest.raises(ValueError, match="form"):
        train_action_models(*_toy_data(120), 2, max_epochs=1, form="delta")
    with pytest.raises(Exception, match="model_form"):
        EBNNConfig(model_form="delta")


def test_slope_summary_of_the_identity_model():
    # a residual model with W2 = 0 predicts "nothing changes": ∂M/∂s = I exactly
    from teachbot.agents.ebnn.analysis import model_slope_summary

    net = PerActionMLP(7, 46, 15, 47, torch.Generator().manual_seed(0))
    with torch.no_grad():
        net.w2.zero_()
    x = np.random.default_rng(0).random((8, 46)).astype(np.float32)
    a = np.arange(8) % 7
    r = model_slope_summary(ActionModels(net, 0.1, form="residual"), x, a, x)
    assert r["sonar_diag"] == pytest.approx(1.0) and r["sonar_diag_pos"] == 1.0
    assert r["eff_rank"] == pytest.approx(46.0) and r["rank_1pct"] == 46.0
    assert r["rmse"] == pytest.approx(0.0, abs=1e-7) and r["straight_sonar_diag"] == pytest.approx(1.0)
