"""The agent interface: ``act``, ``update``, ``state_dict`` / ``load_state_dict``.

Agents do not own the loop; :mod:`teachbot.train` does. An agent class declares its typed config
(``config_cls``, a frozen dataclass) and is built as ``AgentCls(observation_space, action_space,
config, seed)`` (see :func:`build_agent`). Optional hooks the trainer calls when present:

* ``on_episode_end(buffer) -> dict[str, float]`` after every training episode (PETS retrains its
  model here, EBNN replays episodes);
* ``wants_updates: bool`` (default True): False for agents that learn only in ``on_episode_end``;
* ``make_sampler(env, rng)`` to replace the uniform replay sampler (HER relabelling);
* ``trainer_defaults: dict`` — TrainConfig values this agent needs by default (the user's win),
  e.g. ``{"learning_starts": 0, "batch_size": 30}``.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from teachbot.buffers import Batch
from teachbot.registry import get


@dataclasses.dataclass(frozen=True)
class NoConfig:
    """An agent with no hyperparameters."""


class Agent(ABC):
    config_cls: ClassVar[type] = NoConfig
    wants_updates: ClassVar[bool] = True
    trainer_defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: Any, seed: int = 0):
        self.observation_space = observation_space
        self.action_space = action_space
        self.config = config
        self.seed = seed

    @abstractmethod
    def act(self, obs: Any, explore: bool) -> np.ndarray:
        """The action for one observation (no batch dimension)."""

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step on ``batch``; returns named scalar losses/statistics."""
        return {}

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: tensors, numbers, strings, lists, dicts (weights-only safe)."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        return {}


def build_agent(
    name: str,
    observation_space: gym.Space,
    action_space: gym.Space,
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> Agent:
    """Construct the registered agent ``name`` with its config built from ``overrides``."""
    from teachbot.config import override

    cls: Any = get("agent", name).factory
    cfg = override(cls.config_cls(), overrides or {}, prefix="agent.")
    return cls(observation_space, action_space, cfg, seed)
