"""Seed 004 §2 maths against hand-computed values: weight transfer, U(a), teaching signals, updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.hitl.annotate import label_all, rule_label
from teachbot.agents.hitl.core import HitlNet, distance_gain, expand_inputs, pretrain, teaching_signal
from teachbot.envs.arena import distance_gain as np_distance_gain


def test_transfer_4_to_12_keeps_pretrained_outputs_when_history_is_zero():
    pre = HitlNet(4, 30, 4, generator=torch.Generator().manual_seed(0))
    net = expand_inputs(pre, 12, torch.Generator().manual_seed(1))
    torch.testing.assert_close(net.fc1.weight[:, :4], pre.fc1.weight, rtol=0, atol=0)
    torch.testing.assert_close(net.fc1.bias, pre.fc1.bias, rtol=0, atol=0)
    torch.testing.assert_close(net.fc2.weight, pre.fc2.weight, rtol=0, atol=0)
    torch.testing.assert_close(net.fc2.bias, pre.fc2.bias, rtol=0, atol=0)
    x4 = torch.rand(16, 4, generator=torch.Generator().manual_seed(2)) * 3
    x12 = torch.cat([x4, torch.zeros(16, 8)], 1)  # t-1, t-2 missing at the first step: zeros (§2.3)
    torch.testing.assert_close(net(x12), pre(x4), rtol=0, atol=0)
    # the 8 history columns are random, not copies and not zeros: history changes the output
    assert net.fc1.weight[:, 4:].abs().min() >= 0 and net.fc1.weight[:, 4:].abs().sum() > 1.0
    assert not torch.allclose(net(torch.cat([x4, x4, x4], 1)), pre(x4))
    with pytest.raises(ValueError):
        expand_inputs(net, 4)


def test_distance_gain_hand_cases():
    # t: front 10, rear 50, right 20, left 80 -> the two nearest are front and right
    prev = torch.tensor([[10.0, 50.0, 20.0, 80.0]])
    new = torch.tensor([[13.0, 40.0, 24.0, 90.0]])  # same sensors at t+1: 13 and 24
    expect = np.hypot(13, 24) - np.hypot(10, 20)  # = 27.2947 - 22.3607 = +4.934 (moved away)
    assert float(distance_gain(prev, new)) == pytest.approx(expect, abs=1e-5)
    assert float(distance_gain(new * 0 + prev, prev)) == 0.0
    closer = torch.tensor([[6.0, 90.0, 15.0, 90.0]])  # nearer on both: negative
    assert float(distance_gain(prev, closer)) == pytest.approx(np.hypot(6, 15) - np.hypot(10, 20), abs=1e-5)
    # readings of the other two sensors at t+1 do not matter (Eq. 2 uses d1, d2 of time t)
    other = torch.tensor([[10.0, 2.0, 20.0, 2.0]])
    assert float(distance_gain(prev, other)) == 0.0
    # the env's numpy reward is the same function
    rng = np.random.default_rng(0)
    a, b = rng.uniform(2, 400, (50, 4)), rng.uniform(2, 400, (50, 4))
    np.testing.assert_allclose(
        np_distance_gain(a, b), distance_gain(torch.tensor(a), torch.tensor(b)).numpy()
    )


def test_teaching_signal_eqs_3_4():
    winner = torch.tensor([2, 0, 3])
    u = torch.tensor([1.5, 0.0, -0.1])
    t = teaching_signal(winner, u)
    expect = torch.tensor(
        [[0, 0, 1, 0], [1, 0, 0, 0], [1, 1, 1, 0]], dtype=torch.float32
    )  # U=0 counts as good
    torch.testing.assert_close(t, expect)


def test_online_update_reinforces_good_and_suppresses_bad_actions():
    from gymnasium import spaces

    from teachbot.agents.hitl.agent import HitlAgent, HitlConfig

    obs_space, act_space = spaces.Box(0, 400, (12,), np.float32), spaces.Discrete(4)
    cfg = HitlConfig(pretrain=False, momentum=0.0, weight_decay=0.0, lr=0.5)
    obs = np.array([30, 60, 20, 90] * 3, np.float32)
    away = np.array([40, 50, 30, 90] * 3, np.float32)  # front 30->40, right 20->30: U > 0
    toward = np.array([25, 65, 15, 90] * 3, np.float32)  # U < 0
    for nxt, sign in ((away, +1), (toward, -1)):
        ag = HitlAgent(obs_space, act_space, cfg, seed=0)
        before = ag.outputs(obs)
        w = int(np.argmax(before))
        stats = ag.learn(obs[None], np.array([w]), nxt[None])
        after = ag.outputs(obs)
        assert np.sign(stats["U"]) == sign
        assert np.sign(after[w] - before[w]) == sign  # winner pushed towards T_w (1 good, 0 bad)
        others = np.delete(after - before, w)
        assert np.all(np.sign(others) == -sign)  # the others towards 0 (good) or 1 (bad)
        # the loss reported is the MSE before the step, against Eqs 3-4's target
        target = np.eye(4)[w] if sign > 0 else 1 - np.eye(4)[w]
        assert stats["loss"] == pytest.approx(np.mean((before - target) ** 2), rel=1e-5)


def test_rule_annotator_algorithm_2_on_known_readings():
    #            front rear right left  -> nearest -> action
    readings = np.array(
        [
            [5, 50, 60, 70],  # front -> backward (1)
            [50, 5, 60, 70],  # rear  -> forward (0)
            [50, 60, 5, 70],  # right -> left (3)
            [50, 60, 70, 5],  # left  -> right (2)
            [9, 9, 30, 30],
        ]
    )  # tie front/rear -> first (front) -> backward
    np.testing.assert_array_equal(label_all(readings, rule_label), [1, 0, 3, 2, 1])


def test_pretraining_learns_the_annotation():
    from teachbot.agents.hitl.annotate import random_walk
    from teachbot.envs.arena import make_arena

    walk = random_walk(make_arena(), 100, seed=0)
    labels = label_all(walk["readings"], rule_label)
    res = pretrain(walk["readings"], labels, scale_cm=50.0, epochs=200, lr=2.0, seed=0)
    # majority-class guessing gives max(bincount)/100 (42 % here); the rule is learnable to > 85 %
    assert np.bincount(labels).max() / len(labels) < 0.5
    assert res.accuracy > 0.85
    assert res.losses[-1] < 0.4 * res.losses[0]  # the exponential decline of Fig. 3c
    again = pretrain(walk["readings"], labels, scale_cm=50.0, epochs=200, lr=2.0, seed=0)
    assert again.losses == res.losses  # seeded: identical on CPU
