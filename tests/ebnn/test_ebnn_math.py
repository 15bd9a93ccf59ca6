"""Seed 002's maths against hand-computed values and finite differences: Eq. (2), Eq. (3), LOB*, Tangent-Prop."""

from __future__ import annotations

import pytest
import torch

from teachbot.agents.ebnn import core
from teachbot.agents.ebnn.nets import PerActionMLP

torch.set_num_threads(1)  # tiny nets; threads only contend on the shared 2-core machine


@pytest.fixture
def f64():
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def test_lambda_targets_hand_computed_episodes():
    # episode 0: 3 steps, reaches the goal (+100); episode 1: 2 steps, cut by the time limit
    reward = torch.tensor([[0.0, 0.0, 100.0], [0.0, 0.0, 0.0]])
    qn = torch.tensor([[10.0, 20.0, 999.0], [5.0, 40.0, 777.0]])  # max_a Q(s_{t+1}, a); 999/777 unused
    length = torch.tensor([3, 2])
    mask = torch.arange(3)[None] < length[:, None]
    term = torch.tensor([True, False])
    y = core.lambda_targets(reward, qn, mask, length, term, gamma=0.9, lam=0.7)
    # by hand: 0.9 * (0.3 * 20 + 0.7 * 100) = 68.4; 0.9 * (0.3 * 10 + 0.7 * 68.4) = 45.792
    #          truncated: 0.9 * 40 = 36; 0.9 * (0.3 * 5 + 0.7 * 36) = 24.03
    expected = torch.tensor([[45.792, 68.4, 100.0], [24.03, 36.0, 0.0]])
    torch.testing.assert_close(y, expected)


def test_lambda_zero_is_one_step_q_learning_and_failure_is_minus_100():
    reward = torch.tensor([[0.0, -100.0]])
    qn = torch.tensor([[30.0, 0.0]])
    y = core.lambda_targets(
        reward,
        qn,
        torch.ones(1, 2, dtype=torch.bool),
        torch.tensor([2]),
        torch.tensor([True]),
        gamma=0.9,
        lam=0.0,
    )
    torch.testing.assert_close(y, torch.tensor([[27.0, -100.0]]))


def test_lob_weights_hand_case():
    delta = torch.tensor([[0.1, 0.2, 0.05], [0.6, 0.1, 0.0]])
    length = torch.tensor([3, 2])
    mask = torch.arange(3)[None] < length[:, None]
    a = core.lob_weights(delta, mask, length, delta_max=0.5)
    # ep 0: α_3 = 1 (empty product), α_2 = 1 - 0.2/0.5 = 0.6, α_1 = (1 - 0.1/0.5) * 0.6 = 0.48
    # ep 1: δ_1 = 0.6 > δ_max is clipped: α_1 = 0, α_2 = 1; padding gets 0
    torch.testing.assert_close(a, torch.tensor([[0.48, 0.6, 1.0], [0.0, 1.0, 0.0]]))
    # the optional extension to τ = T multiplies in (1 - δ_T/δ_max): 0.9 for ep 0, 1.0 for ep 1
    a2 = core.lob_weights(delta, mask, length, delta_max=0.5, include_final=True)
    torch.testing.assert_close(a2, torch.tensor([[0.432, 0.54, 0.9], [0.0, 0.8, 0.0]]))


def _rollout(models, s0, actions):
    """The explanation of an episode: every state predicted by the models from the one before."""
    states = [s0]
    for a in actions[:-1]:
        out = models.one(states[-1], torch.tensor(a))
        states.append(states[-1] + out[:-1])
    return states


def _composed_target(q, models, s0, actions, a_star, terminated, gamma, lam):
    """Eq. (2) as a function of s_0 through the models, actions (and the argmax actions) fixed."""
    states = _rollout(models, s0, actions)
    T = len(actions)
    last = models.one(states[-1], torch.tensor(actions[-1]))
    if terminated:
        tgt = last[-1] * core.Q_SCALE  # the model's reward prediction for the final action
    else:
        s_next = states[-1] + last[:-1]
        tgt = gamma * q.one(s_next, torch.tensor(a_star[T - 1]))[0] * core.Q_SCALE
    for t in range(T - 2, -1, -1):
        qmax = q.one(states[t + 1], torch.tensor(a_star[t]))[0] * core.Q_SCALE
        tgt = gamma * ((1 - lam) * qmax + lam * tgt)
    return tgt


@pytest.mark.parametrize("terminated", [True, False])
def test_ebnn_slopes_match_finite_differences_of_composed_models(f64, terminated):
    g = torch.Generator().manual_seed(3)
    D, A = 5, 3
    models = PerActionMLP(A, D, 6, D + 1, g)
    q = PerActionMLP(A, D, 4, 1, g)
    with torch.no_grad():  # make Q and the models' reward output non-trivial
        q.w2.mul_(3.0)
        models.w2[..., -1].mul_(4.0)
    actions = [1, 0, 2, 1]
    s0 = torch.rand(D, generator=g)
    states = _rollout(models, s0, actions)
    obs = torch.stack(states)
    last = models.one(states[-1], torch.tensor(actions[-1]))
    next_obs = torch.stack(states[1:] + [states[-1] + last[:-1]]).detach()
    a = torch.tensor(actions)
    a_star = q.all(next_obs)[..., 0].argmax(-1).tolist()
    jac, gr = core.model_jacobians(models, obs.detach(), a)
    T = len(actions)
    slopes = core.ebnn_slopes(
        q,
        next_obs[None],
        jac[None],
        gr[None],
        torch.ones(1, T, dtype=torch.bool),
        torch.tensor([T]),
        torch.tensor([terminated]),
        0.9,
        0.7,
    )[0]
    eps = 1e-6
    fd = torch.zeros(D)
    for j in range(D):
        e = torch.zeros(D)
        e[j] = eps
        hi = _composed_target(q, models, s0 + e, actions, a_star, terminated, 0.9, 0.7)
        lo = _composed_target(q, models, s0 - e, actions, a_star, terminated, 0.9, 0.7)
        fd[j] = (hi - lo) / (2 * eps)
    assert fd.abs().max() > 1.0  # the slope is not trivially zero
    torch.testing.assert_close(slopes[0], fd, rtol=1e-5, atol=1e-6)


def test_q_input_grads_match_finite_differences(f64):
    g = torch.Generator().manual_seed(0)
    q = PerActionMLP(4, 6, 8, 1, g)
    s = torch.rand(5, 6, generator=g)
    a = torch.tensor([0, 1, 2, 3, 1])
    grad = core.q_input_grads(q, s, a)
    eps = 1e-6
    for j in range(6):
        e = torch.zeros(6)
        e[j] = eps
        fd = (q.taken(s + e, a) - q.taken(s - e, a))[:, 0] / (2 * eps) * core.Q_SCALE
        torch.testing.assert_close(grad[:, j], fd.detach(), rtol=1e-6, atol=1e-8)
    # the closed-form input gradient the Tangent-Prop fit uses equals the autograd Jacobian
    out, closed = q.taken_with_input_grad(s, a)
    torch.testing.assert_close(closed * core.Q_SCALE, grad)
    torch.testing.assert_close(out, q.taken(s, a)[:, 0])


def test_tangent_prop_fits_slopes_not_only_values():
    g = torch.Generator().manual_seed(1)
    q = PerActionMLP(2, 4, 8, 1, g, zero_output=False)
    s = torch.rand(3, 4, generator=g)
    a = torch.tensor([0, 0, 1])
    y = torch.tensor([10.0, -20.0, 30.0])
    slope = torch.tensor([[50.0, 0.0, -50.0, 0.0]]).repeat(3, 1)
    opt = torch.optim.Adam(q.parameters(), lr=3e-2)
    core.fit_q(q, opt, s, a, y, slope, torch.ones(3), slope_gain=1.0, steps=500)
    torch.testing.assert_close(core.q_input_grads(q, s, a), slope, atol=2.0, rtol=0.0)
    torch.testing.assert_close(q.taken(s, a)[:, 0].detach() * core.Q_SCALE, y, atol=1.0, rtol=0.0)
    # weight 0 (LOB* says "do not trust this slope"): the slope is not fitted
    q2 = PerActionMLP(2, 4, 8, 1, torch.Generator().manual_seed(1), zero_output=False)
    core.fit_q(q2, torch.optim.Adam(q2.parameters(), lr=3e-2), s, a, y, slope, torch.zeros(3), 1.0, 500)
    assert (core.q_input_grads(q2, s, a) - slope).abs().max() > 10.0


def test_per_action_nets_batched_equals_one_by_one():
    g = torch.Generator().manual_seed(2)
    net = PerActionMLP(7, 46, 8, 1, g)
    x = torch.rand(9, 46, generator=g)
    a = torch.randint(0, 7, (9,), generator=g)
    allq = net.all(x)
    torch.testing.assert_close(net.taken(x, a), allq[torch.arange(9), a])
    torch.testing.assert_close(net.one(x[4], a[4]), allq[4, a[4]])
    assert torch.all(PerActionMLP(7, 46, 8, 1, g, zero_output=True).all(x) == 0)  # "initially Q = 0"


def test_attention_sees_only_the_sensors_a_q_net_reads():
    # a Q net with no weights from the sonars and laser: its sonar/laser attention is exactly 0,
    # its camera attention equals the hand-computed mean |W1 ((1 - h²) ⊙ w2)| over the camera inputs
    from teachbot.agents.ebnn.analysis import GROUPS, attention
    from teachbot.agents.ebnn.nets import PerActionMLP

    q = PerActionMLP(7, 46, 8, 1, torch.Generator().manual_seed(0))
    with torch.no_grad():
        q.w1[:, :34] = 0.0
    x = torch.rand(20, 46, generator=torch.Generator().manual_seed(1))
    att = attention(q, x.numpy())
    assert att["sonar"] == 0.0 and att["laser"] == 0.0 and att["camera"] > 0
    with torch.no_grad():
        a = q.all(x)[..., 0].argmax(-1)
        h = torch.tanh(torch.einsum("bi,bih->bh", x, q.w1[a]) + q.b1[a])
        g = torch.einsum("bh,bih->bi", (1 - h * h) * q.w2[a, :, 0], q.w1[a])
    expect = float(g[:, GROUPS["camera"]].abs().mean()) * 100.0
    assert abs(att["camera_per_sensor"] - expect) < 1e-4 * max(1.0, expect)
