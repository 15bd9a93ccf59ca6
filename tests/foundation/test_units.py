"""Unit tests of the foundation against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from teachbot.buffers import ReplayBuffer
from teachbot.envs.point import make_point_reach
from teachbot.io import CheckpointError, atomic_write_text
from teachbot.safety import (
    EmergencyStop,
    InvalidActionError,
    SafetyError,
    SafetyLayer,
    SafetyLimits,
    validate_action,
)
from teachbot.stats import mean_ci, welch


def test_validate_action():
    box = spaces.Box(-1, 1, (2,), np.float32)
    np.testing.assert_array_equal(validate_action([2.0, -0.5], box), np.array([1.0, -0.5], np.float32))
    for bad, msg in [([np.nan, 0], "NaN"), ([0, 0, 0], "shape"), ("x", "not numeric"), ([np.inf, 0], "inf")]:
        with pytest.raises(InvalidActionError, match=msg):
            validate_action(bad, box)
    d = spaces.Discrete(4)
    assert validate_action(3, d) == 3 and validate_action(np.int64(0), d) == 0
    for bad in (4, -1, 1.5, "a", [1, 2]):
        with pytest.raises(InvalidActionError):
            validate_action(bad, d)


def test_safety_filter_limits_and_max_delta():
    s = SafetyLayer(
        SafetyLimits(
            low=np.array([-1.0, 0.0]),
            high=np.array([1.0, 2.0]),
            max_delta=np.array([0.1, 0.5]),
            effort_limit=np.array([3.0, 3.0]),
        )
    )
    # hand-computed: x limited by max_delta (0.5 + 0.1), y by the upper limit 2.0
    np.testing.assert_allclose(s.filter(np.array([5.0, 9.0]), np.array([0.5, 1.8])), [0.6, 2.0])
    np.testing.assert_allclose(s.filter(np.array([-5.0, -9.0]), np.array([-0.95, 0.2])), [-1.0, 0.0])
    # present state outside the limits (e.g. pushed): the command moves back, never further out
    np.testing.assert_allclose(s.filter(np.array([2.0, 1.0]), np.array([1.3, 1.0])), [1.0, 1.0])
    with pytest.raises(InvalidActionError):
        s.filter(np.array([np.nan, 0.0]), np.zeros(2))
    assert not s.check_effort(np.array([2.9, -2.9]))
    assert s.check_effort(np.array([0.0, -3.5])) and s.lockdown and "joints [1]" in s.lockdown_reason
    with pytest.raises(SafetyError, match="locked down"):
        s.filter(np.zeros(2), np.zeros(2))
    s.reset()
    s.estop()
    with pytest.raises(EmergencyStop):
        s.filter(np.zeros(2), np.zeros(2))
    s.reset()
    with pytest.raises(EmergencyStop):  # a reset does not clear the e-stop
        s.filter(np.zeros(2), np.zeros(2))
    s.reset_estop()
    s.filter(np.zeros(2), np.zeros(2))


def test_effort_lockdown_ends_the_episode_with_a_stop():
    env = make_point_reach(effort_limit=0.5, action_scale=0.2)
    env.reset(seed=0)
    assert not env.step(np.array([0.1, 0.1]))[2]  # residual error 0.4*0.02, effort 0.08 < 0.5
    # a full step: the servo covers 60 % of 0.2, residual 0.08 x effort gain 10 = 0.8 > 0.5
    _, _, term, _, info = env.step(np.array([1.0, 1.0]))
    assert term and info["lockdown"] and "over limit" in info["lockdown_reason"]
    np.testing.assert_allclose(env.robot.target, env.robot.pos)  # stopped where it is


def test_point_reach_goal_outside_workspace_is_an_error():
    env = make_point_reach()
    with pytest.raises(ValueError, match="outside the workspace"):
        env.reset(seed=0, options={"goal": [3.0, 0.0]})


def _space():
    return spaces.Box(-10, 10, (2,), np.float32), spaces.Box(-1, 1, (1,), np.float32)


def test_buffer_ring_episode_bookkeeping_and_round_trip(tmp_path):
    obs_s, act_s = _space()
    b = ReplayBuffer(5, obs_s, act_s)
    for ep_len in (3, 4):
        for t in range(ep_len):
            b.add(
                np.array([t, ep_len], np.float32),
                [0.1 * t],
                -1.0,
                np.array([t + 1, ep_len], np.float32),
                False,
                t == ep_len - 1,
            )
    # 7 transitions in a ring of 5: slots 0,1 hold the 2nd episode's t=2,3; slot 2 its... (hand-traced)
    assert len(b) == 5 and b.pos == 2 and b.n_episodes == 2
    np.testing.assert_array_equal(b.episode, [1, 1, 0, 1, 1])
    np.testing.assert_array_equal(b.t, [2, 3, 2, 0, 1])
    np.testing.assert_array_equal(b.ep_len, [4, 4, 3, 4, 4])
    eps = b.episodes()
    assert len(eps) == 1 and eps[0].tolist() == [3, 4, 0, 1]  # episode 0 is partly overwritten
    path = b.save(tmp_path / "buf.npz")
    c = ReplayBuffer(5, obs_s, act_s)
    c.load(path)
    for k in ("action", "reward", "episode", "t", "ep_len", "truncated"):
        np.testing.assert_array_equal(getattr(b, k), getattr(c, k))
    np.testing.assert_array_equal(b.obs["_"], c.obs["_"])
    assert (c.pos, c.size, c.n_episodes) == (2, 5, 2)
    with pytest.raises(CheckpointError, match="capacity"):
        ReplayBuffer(6, obs_s, act_s).load(path)
    (tmp_path / "bad.npz").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="bad.npz"):
        c.load(tmp_path / "bad.npz")


def test_buffer_sampling_is_seeded():
    obs_s, act_s = _space()
    b = ReplayBuffer(100, obs_s, act_s)
    for i in range(50):
        b.add(np.array([i, 0], np.float32), [0.0], float(i), np.array([i, 1], np.float32), False, False)
    x = b.sample(8, np.random.default_rng(1)).reward
    y = b.sample(8, np.random.default_rng(1)).reward
    np.testing.assert_array_equal(x, y)
    assert set(x.tolist()) <= set(range(50))


def test_welch_against_a_known_case():
    # Welch's textbook example (equal n): a = [19.8 .. ], checked against R's t.test(a, b)
    a = np.array([27.5, 21.0, 19.0, 23.6, 17.0, 17.9, 16.9, 20.1, 21.9, 22.6, 23.1, 19.6, 19.0, 21.7, 21.4])
    b = np.array([27.1, 22.0, 20.8, 23.4, 23.4, 23.5, 25.8, 22.0, 24.8, 20.2, 21.9, 22.1, 22.9, 20.5, 24.4])
    w = welch(a, b)
    assert w.t == pytest.approx(-2.46, abs=0.01)
    assert w.df == pytest.approx(24.9, abs=0.1)
    assert w.p == pytest.approx(0.021, abs=0.001)


def test_mean_ci_hand_computed():
    m, h = mean_ci(np.array([[1.0], [2.0], [3.0]]))
    # sd = 1, n = 3, t_{0.975, 2} = 4.3027
    assert m[0] == pytest.approx(2.0) and h[0] == pytest.approx(4.3027 / np.sqrt(3), rel=1e-4)


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    from teachbot.io import atomic_write

    p = atomic_write_text(tmp_path / "f.txt", "old")

    def boom(f):
        f.write(b"half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(p, boom)
    assert p.read_text() == "old" and list(tmp_path.iterdir()) == [p]
