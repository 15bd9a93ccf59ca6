"""Hindsight Experience Replay as a replay-buffer goal relabeller (Deep RL for Robotic Manipulation, §2.1.4; Andrychowicz et al.).

It is an agent's replay choice (as SB3's ``replay_buffer_class``): the default
:meth:`teachbot.agents.base.Agent.make_sampler` builds ``HERSampler(env.compute_reward, strategy, k)``
when the user's ``her_strategy`` (``[trainer]`` / ``--set her_strategy=future``) is not ``"none"``,
and the trainer calls ``.sample(buffer, batch_size, rng)`` instead of uniform replay; agents that
own their replay refuse the request with a ConfigError. A fraction ``k / (k + 1)`` of each batch (rounded to the nearest transition) gets a
substituted goal; its reward is recomputed with the env's vectorised ``compute_reward``.

Strategies (Deep RL for Robotic Manipulation, §2.1.4), for a transition at step ``t`` of an episode of length ``L``; the
substituted goal is the *achieved goal after* step ``j`` (``next_obs["achieved_goal"]``), as in
OpenAI baselines and SB3, so ``j = t`` gives the transition its own outcome and reward 0:

* ``final``   -- ``j = L - 1`` (the episode's final achieved goal);
* ``future``  -- ``j ~ U{t, ..., L - 1}`` (observed at or after the transition);
* ``episode`` -- ``j ~ U{j0, ..., L - 1}`` (anywhere in the same episode; ``j0`` is the episode's
  first step still in the ring);
* ``random``  -- the achieved goal of a uniformly random stored transition.

The ring buffer keeps every episode's transitions contiguous (mod capacity), so step ``j`` of the
episode holding slot ``i`` at step ``t`` lives in slot ``(i - t + j) % capacity``. Two cases need care:

* the **still-running episode** has ``ep_len == 0``; its length so far is ``t`` of the newest slot
  plus one, so relabelling uses only the steps already stored;
* an episode **partly overwritten** by the ring (only the oldest one can be) lost its first steps:
  the oldest surviving slot is ``pos`` (when the ring is full) and ``j0 = t[pos]`` if that slot
  belongs to the same episode. ``future`` and ``final`` never look backwards, so they are unaffected.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from teachbot.buffers import Batch, ReplayBuffer

Strategy = Literal["final", "future", "episode", "random"]
STRATEGIES: tuple[str, ...] = ("final", "future", "episode", "random")


class HERSampler:
    """Sample a batch and relabel ``round(batch_size * k / (k + 1))`` of it with hindsight goals."""

    def __init__(self, compute_reward: Callable[..., Any], strategy: str = "future", k: int = 4):
        if strategy not in STRATEGIES:
            raise ValueError(f"her_strategy={strategy!r}: must be one of {', '.join(STRATEGIES)}")
        if k < 0:
            raise ValueError(f"her_k={k}: must be >= 0")
        self.compute_reward = compute_reward
        self.strategy = strategy
        self.k = int(k)
        self.her_ratio = self.k / (self.k + 1.0)

    def n_relabel(self, batch_size: int) -> int:
        return int(round(batch_size * self.her_ratio))

    def episode_bounds(self, buffer: ReplayBuffer, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(first surviving step j0, length so far L) of the episode of each slot in ``idx``."""
        cap = buffer.capacity
        ep, t = buffer.episode[idx], buffer.t[idx]
        length = np.take(buffer.ep_len, idx)  # a copy
        running = length == 0
        if running.any():
            newest = (buffer.pos - 1) % cap
            length[running] = buffer.t[newest] + 1  # only the running episode can have ep_len 0
        j0 = np.zeros_like(t)
        if buffer.size == cap:
            oldest = buffer.pos % cap
            head_lost = ep == buffer.episode[oldest]
            j0[head_lost] = buffer.t[oldest]
        return j0, length

    def relabel_steps(self, buffer: ReplayBuffer, idx: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Slots whose ``next_obs['achieved_goal']`` becomes the new goal of each transition in ``idx``."""
        cap = buffer.capacity
        if self.strategy == "random":
            return rng.integers(0, buffer.size, size=len(idx))
        t = buffer.t[idx]
        j0, length = self.episode_bounds(buffer, idx)
        if self.strategy == "final":
            j = length - 1
        elif self.strategy == "future":
            j = t + (rng.random(len(idx)) * (length - t)).astype(np.int64)  # U{t, ..., L-1}
        else:  # episode
            j = j0 + (rng.random(len(idx)) * (length - j0)).astype(np.int64)  # U{j0, ..., L-1}
        return (idx - t + j) % cap

    def sample(self, buffer: ReplayBuffer, batch_size: int, rng: np.random.Generator) -> Batch:
        if not buffer.dict_obs:
            raise TypeError(
                "HER needs a goal-conditioned env (dict observations with achieved/desired goals)"
            )
        idx = buffer.sample_indices(batch_size, rng)
        batch = buffer.gather(idx)  # fresh arrays (gathered copies): relabelled in place below
        n = self.n_relabel(batch_size)
        if n == 0:
            return batch
        her = idx[:n]  # the indices are i.i.d. uniform, so relabelling the first n is unbiased
        src = self.relabel_steps(buffer, her, rng)
        goals = np.take(buffer.next_obs["achieved_goal"], src, axis=0)
        obs, next_obs = batch.obs, batch.next_obs
        assert isinstance(obs, dict) and isinstance(next_obs, dict)
        obs["desired_goal"][:n] = goals
        next_obs["desired_goal"][:n] = goals
        batch.reward[:n] = self.compute_reward(next_obs["achieved_goal"][:n], goals, None)
        return batch
