"""Replay buffer and episode storage, saved as ``.npz`` (an open format: one array per field).

File format of ``buffer.npz`` (arrays hold the first ``size`` rows of the ring; the ring's
write position is ``pos``):

=================  =====================================================================
``obs/<key>``      observation (``obs/_`` for non-dict observations), float32 or int64
``next_obs/<key>`` observation after the action
``action``         (capacity, *action_shape)
``reward``         (capacity,) float32
``terminated``     (capacity,) float32: 1 if the episode ended in a terminal state
``truncated``      (capacity,) float32: 1 if the episode was cut by a time limit
``episode``        (capacity,) int64: global episode number of the transition
``t``              (capacity,) int64: step index inside the episode
``ep_len``         (capacity,) int64: length of the transition's episode, 0 while it runs
``meta``           [capacity, pos, size, n_episodes, version]
=================  =====================================================================

HER (:mod:`teachbot.agents.her`) uses ``episode``/``t``/``ep_len`` to find the transitions of
the same episode in the ring, without keeping a separate episode list.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple, Protocol

import gymnasium as gym
import numpy as np

from teachbot.io import CheckpointError, atomic_savez

Obs = dict[str, np.ndarray] | np.ndarray
_VERSION = 1


class Batch(NamedTuple):
    """A batch of B transitions (numpy; agents convert to tensors).

    obs: (B, *obs_shape) or dict of such arrays for dict observations.
    action: (B, *action_shape).  reward: (B,).  next_obs: like obs.
    terminated: (B,) 1.0 where the next state is terminal (no bootstrapping).
    """

    obs: Obs
    action: np.ndarray
    reward: np.ndarray
    next_obs: Obs
    terminated: np.ndarray


def _keys(space: gym.Space) -> dict[str, gym.Space]:
    if isinstance(space, gym.spaces.Dict):
        return dict(space.spaces)
    return {"_": space}


def _dtype(space: gym.Space) -> Any:
    return np.int64 if isinstance(space, gym.spaces.Discrete) else np.float32


class ReplayBuffer:
    """A ring buffer of transitions that also knows the episode each transition belongs to."""

    def __init__(self, capacity: int, observation_space: gym.Space, action_space: gym.Space):
        if capacity <= 0:
            raise ValueError(f"capacity={capacity}: must be > 0")
        self.capacity = int(capacity)
        self.observation_space, self.action_space = observation_space, action_space
        self.dict_obs = isinstance(observation_space, gym.spaces.Dict)
        self.obs = {
            k: np.zeros((capacity, *(s.shape or ())), _dtype(s)) for k, s in _keys(observation_space).items()
        }
        self.next_obs = {k: np.zeros_like(v) for k, v in self.obs.items()}
        self.action = np.zeros((capacity, *(action_space.shape or ())), _dtype(action_space))
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.truncated = np.zeros(capacity, np.float32)
        self.episode = np.full(capacity, -1, np.int64)
        self.t = np.zeros(capacity, np.int64)
        self.ep_len = np.zeros(capacity, np.int64)
        self.pos = 0
        self.size = 0
        self.n_episodes = 0  # finished episodes
        self.added = 0  # transitions added since construction/load (a monotonic count)
        self._ep_t = 0
        self._ep_slots: list[int] = []

    def __len__(self) -> int:
        return self.size

    def add(
        self, obs: Obs, action: Any, reward: float, next_obs: Obs, terminated: bool, truncated: bool
    ) -> int:
        """Store one transition; returns its slot. Ends the episode when terminated or truncated."""
        i = self.pos
        o: Any = obs if self.dict_obs else {"_": obs}
        no: Any = next_obs if self.dict_obs else {"_": next_obs}
        for k in self.obs:
            self.obs[k][i] = o[k]
            self.next_obs[k][i] = no[k]
        self.action[i] = action
        self.reward[i] = reward
        self.terminated[i] = float(terminated)
        self.truncated[i] = float(truncated)
        self.episode[i] = self.n_episodes
        self.t[i] = self._ep_t
        self.ep_len[i] = 0
        self._ep_slots.append(i)
        self._ep_t += 1
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.added += 1
        if terminated or truncated:
            self.end_episode()
        return i

    def end_episode(self) -> None:
        """Close the running episode (also called when a run is interrupted mid-episode)."""
        if not self._ep_slots:
            return
        slots = np.asarray(self._ep_slots)
        keep = self.episode[slots] == self.n_episodes  # slots not yet overwritten by the ring
        self.ep_len[slots[keep]] = self._ep_t
        self.truncated[slots[-1]] = max(self.truncated[slots[-1]], 1.0 - self.terminated[slots[-1]])
        self.n_episodes += 1
        self._ep_t = 0
        self._ep_slots = []

    def gather(self, idx: np.ndarray) -> Batch:
        """The transitions in slots ``idx``, as fresh arrays (copies the caller may modify)."""

        def take(v: np.ndarray) -> np.ndarray:
            return np.take(v, idx, axis=0)  # what v[idx] gives, about twice as fast

        def pick(d: dict[str, np.ndarray]) -> Obs:
            out = {k: take(v) for k, v in d.items()}
            return out if self.dict_obs else out["_"]

        return Batch(
            pick(self.obs), take(self.action), take(self.reward), pick(self.next_obs), take(self.terminated)
        )

    def newest(self) -> int:
        """The slot of the most recently added transition."""
        if self.size == 0:
            raise ValueError("the replay buffer is empty: no newest transition")
        return (self.pos - 1) % self.capacity

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return rng.integers(0, self.size, size=batch_size)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        return self.gather(self.sample_indices(batch_size, rng))

    def episodes(self) -> list[np.ndarray]:
        """Slots of each finished episode still fully in the buffer, oldest first, in time order."""
        valid = self.ep_len[: self.size] > 0
        eps = self.episode[: self.size][valid]
        slots = np.flatnonzero(valid)
        out = []
        for e in np.unique(eps):
            s = slots[eps == e]
            s = s[np.argsort(self.t[s])]
            if len(s) == self.ep_len[s[0]]:
                out.append(s)
        return out

    # -- persistence -------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        n = self.size  # rows [size, capacity) are empty: not written
        arrays: dict[str, np.ndarray] = {}
        for k in self.obs:
            arrays[f"obs/{k}"] = self.obs[k][:n]
            arrays[f"next_obs/{k}"] = self.next_obs[k][:n]
        for name in ("action", "reward", "terminated", "truncated", "episode", "t", "ep_len"):
            arrays[name] = getattr(self, name)[:n]
        arrays["meta"] = np.array([self.capacity, self.pos, self.size, self.n_episodes, _VERSION], np.int64)
        return atomic_savez(path, **arrays)

    def load(self, path: str | Path) -> None:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                meta = z["meta"]
                if int(meta[0]) != self.capacity:
                    raise CheckpointError(
                        f"buffer {p}: capacity {int(meta[0])} != configured {self.capacity}"
                    )
                n = int(meta[2])
                for k in self.obs:
                    self.obs[k][:n] = z[f"obs/{k}"]
                    self.next_obs[k][:n] = z[f"next_obs/{k}"]
                for name in ("action", "reward", "terminated", "truncated", "episode", "t", "ep_len"):
                    getattr(self, name)[:n] = z[name]
                self.pos, self.size, self.n_episodes = int(meta[1]), int(meta[2]), int(meta[3])
                self.added = self.size
        except (OSError, KeyError, ValueError) as e:
            raise CheckpointError(f"replay buffer {str(p)!r} is corrupt or incompatible: {e}") from None
        self._ep_t, self._ep_slots = 0, []


@dataclass(frozen=True)
class ReplayRequest:
    """What replay the user asked for (``[trainer] her_strategy`` / ``her_k``); the agent's
    :meth:`~teachbot.agents.base.Agent.make_sampler` turns it into a sampler or refuses it."""

    her_strategy: Literal["none", "future", "final", "episode", "random"] = "none"
    her_k: int = 4


class Sampler(Protocol):
    """Draws the batch an agent's ``update`` gets from the trainer's replay buffer."""

    def sample(self, buffer: ReplayBuffer, batch_size: int, rng: np.random.Generator) -> Batch: ...


class UniformSampler:
    """Uniform sampling of stored transitions (the default replay)."""

    def sample(self, buffer: ReplayBuffer, batch_size: int, rng: np.random.Generator) -> Batch:
        return buffer.sample(batch_size, rng)


class LatestSampler:
    """The newest transition only (a batch of 1): online learners that update once per step.

    ``once=True`` (IDK-DQN, which keeps its own replay of what it decided): each newest transition
    is handed out once, and an empty batch until the next one is added. ``once=False`` (HITL's
    online U(a) update): always the newest transition, however often ``sample`` is called.
    """

    def __init__(self, once: bool = True):
        self.once = once
        self._last: int | None = None

    def sample(self, buffer: ReplayBuffer, batch_size: int, rng: np.random.Generator) -> Batch:
        fresh = buffer.added != self._last
        self._last = buffer.added
        idx = [buffer.newest()] if (fresh or not self.once) else []
        return buffer.gather(np.array(idx, np.int64))
