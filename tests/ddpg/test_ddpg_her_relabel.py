"""HER relabelling against hand-made episodes: exact slots, goals and rewards for every strategy."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from teachbot.agents.her import HERSampler
from teachbot.buffers import ReplayBuffer

OBS = spaces.Dict(
    {
        "observation": spaces.Box(-1e3, 1e3, (1,), np.float32),
        "achieved_goal": spaces.Box(-1e3, 1e3, (1,), np.float32),
        "desired_goal": spaces.Box(-1e3, 1e3, (1,), np.float32),
    }
)
ACT = spaces.Box(-1, 1, (1,), np.float32)


def reward_fn(achieved, desired, info=None):
    """Sparse reward: 0 within 0.5 of the goal, -1 outside (vectorised, like Fetch)."""
    return -(np.abs(np.asarray(achieved) - np.asarray(desired))[..., 0] > 0.5).astype(np.float32)


def add_episode(
    buf: ReplayBuffer, ep_id: int, length: int, goal: float = -99.0, finish: bool = True
) -> list[int]:
    """Step t of episode e has next achieved goal 10*e + t (so a goal names its source step)."""
    slots = []
    for t in range(length):
        o = {"observation": [t], "achieved_goal": [10 * ep_id + t - 1], "desired_goal": [goal]}
        no = {"observation": [t + 1], "achieved_goal": [10 * ep_id + t], "desired_goal": [goal]}
        last = finish and t == length - 1
        slots.append(buf.add(o, [0.0], -1.0, no, False, last))
    return slots


class StubRng:
    """Returns fixed values so relabelled indices are exactly predictable."""

    def __init__(self, random=None, integers=None):
        self._random, self._integers = random, integers

    def random(self, n):
        return np.asarray(self._random[:n], float)

    def integers(self, lo, hi, size):
        return np.asarray(self._integers[:size], np.int64)


def two_episodes() -> ReplayBuffer:
    buf = ReplayBuffer(20, OBS, ACT)
    add_episode(buf, 0, 3)  # slots 0, 1, 2; next ag 0, 1, 2
    add_episode(buf, 1, 4)  # slots 3..6; next ag 10..13
    return buf


def test_final_picks_last_step_of_same_episode():
    buf = two_episodes()
    s = HERSampler(reward_fn, "final", 4)
    src = s.relabel_steps(buf, np.array([0, 1, 2, 3, 5, 6]), np.random.default_rng(0))
    np.testing.assert_array_equal(src, [2, 2, 2, 6, 6, 6])


def test_future_range_is_t_to_end():
    buf = two_episodes()
    s = HERSampler(reward_fn, "future", 4)
    # j = t + floor(u * (L - t)): u = 0 gives the transition itself, u -> 1 gives the last step
    src = s.relabel_steps(buf, np.array([3, 3, 4, 4, 1]), StubRng(random=[0.0, 0.999, 0.0, 0.5, 0.6]))
    # slot 3 (t=0, L=4): j=0 -> 3, j=3 -> 6; slot 4 (t=1): j=1 -> 4, j=1+floor(1.5)=2 -> 5; slot 1 (t=1, L=3): j=1+1=2
    np.testing.assert_array_equal(src, [3, 6, 4, 5, 2])
    # statistically: from slot 4 (t=1) every future slot 4, 5, 6 occurs, nothing else
    many = s.relabel_steps(buf, np.full(3000, 4), np.random.default_rng(1))
    vals, counts = np.unique(many, return_counts=True)
    np.testing.assert_array_equal(vals, [4, 5, 6])
    assert counts.min() > 850  # uniform: ~1000 each (binomial sd ~26)


def test_episode_strategy_covers_whole_episode_only():
    buf = two_episodes()
    s = HERSampler(reward_fn, "episode", 4)
    src = s.relabel_steps(buf, np.array([6, 6, 2]), StubRng(random=[0.0, 0.999, 0.0]))
    np.testing.assert_array_equal(src, [3, 6, 0])  # backwards is allowed: step 0 of each episode
    many = s.relabel_steps(buf, np.full(2000, 5), np.random.default_rng(2))
    np.testing.assert_array_equal(np.unique(many), [3, 4, 5, 6])


def test_random_strategy_uses_any_stored_transition():
    buf = two_episodes()
    s = HERSampler(reward_fn, "random", 4)
    src = s.relabel_steps(buf, np.array([0, 1]), StubRng(integers=[5, 1]))
    np.testing.assert_array_equal(src, [5, 1])
    many = s.relabel_steps(buf, np.zeros(2000, np.int64), np.random.default_rng(3))
    np.testing.assert_array_equal(np.unique(many), np.arange(7))


def test_ring_overwrite_and_running_episode():
    buf = ReplayBuffer(5, OBS, ACT)
    add_episode(buf, 0, 3)  # slots 0, 1, 2
    add_episode(buf, 1, 3)  # slots 3, 4, 0: ep 0 lost its step 0; pos = 1
    s = HERSampler(reward_fn, "episode", 4)
    j0, length = s.episode_bounds(buf, np.array([1, 2, 3, 0]))
    np.testing.assert_array_equal(j0, [1, 1, 0, 0])  # ep 0 starts at its step 1 now
    np.testing.assert_array_equal(length, [3, 3, 3, 3])
    many = s.relabel_steps(buf, np.full(1000, 2), np.random.default_rng(4))
    np.testing.assert_array_equal(np.unique(many), [1, 2])  # never slot 0, which holds ep 1 now
    np.testing.assert_array_equal(HERSampler(reward_fn, "final").relabel_steps(buf, np.array([3]), None), [0])
    # a running episode (ep_len 0) relabels within the steps stored so far
    add_episode(buf, 2, 2, finish=False)  # slots 1, 2, still running; pos = 3
    np.testing.assert_array_equal(buf.ep_len[[1, 2]], [0, 0])
    np.testing.assert_array_equal(
        HERSampler(reward_fn, "final").relabel_steps(buf, np.array([1, 2]), None), [2, 2]
    )
    fut = HERSampler(reward_fn, "future").relabel_steps(buf, np.full(500, 1), np.random.default_rng(5))
    np.testing.assert_array_equal(np.unique(fut), [1, 2])
    _, length = s.episode_bounds(buf, np.array([1, 3]))
    np.testing.assert_array_equal(length, [2, 3])


@pytest.mark.parametrize("k,n", [(4, 8), (1, 5), (0, 0)])
def test_sample_relabels_fraction_and_recomputes_rewards(k, n):
    buf = two_episodes()
    s = HERSampler(reward_fn, "final", k)
    b = s.sample(buf, 10, np.random.default_rng(6))
    assert s.n_relabel(10) == n  # round(10 * k / (k + 1))
    idx = np.random.default_rng(6).integers(0, buf.size, 10)  # the same draw as sample()
    final_goal = np.where(buf.episode[idx] == 0, 2.0, 13.0)
    dg = b.obs["desired_goal"][:, 0]
    np.testing.assert_array_equal(dg[:n], final_goal[:n])
    np.testing.assert_array_equal(b.next_obs["desired_goal"][:n, 0], final_goal[:n])
    np.testing.assert_array_equal(dg[n:], -99.0)  # untouched: the real goal
    ag = b.next_obs["achieved_goal"][:, 0]
    np.testing.assert_array_equal(b.reward[:n], np.where(np.abs(ag[:n] - final_goal[:n]) > 0.5, -1.0, 0.0))
    np.testing.assert_array_equal(b.reward[n:], -1.0)  # stored env rewards
    assert (buf.obs["desired_goal"] == -99.0)[: buf.size].all()  # the buffer itself is not modified


def test_bad_strategy_and_flat_obs_fail_clearly():
    with pytest.raises(ValueError, match="her_strategy"):
        HERSampler(reward_fn, "futur")
    flat = ReplayBuffer(4, spaces.Box(-1, 1, (2,), np.float32), ACT)
    flat.add(np.zeros(2), [0.0], 0.0, np.zeros(2), False, True)
    with pytest.raises(TypeError, match="goal-conditioned"):
        HERSampler(reward_fn, "future").sample(flat, 2, np.random.default_rng(0))
