"""The agent interface: ``act``, ``update``, ``state_dict`` / ``load_state_dict``, plus declared hooks.

Agents do not own the loop; :func:`teachbot.rollout.rollout` does (driven by
:class:`teachbot.train.Trainer` for training). An agent class declares its typed config
(``config_cls``, a frozen dataclass) and is built as ``AgentCls(observation_space, action_space,
config, seed)`` (see :func:`build_agent`). Every optional hook is declared here with its default, so
the trainer calls it unconditionally (no ``hasattr``); override what you need:

* ``reset()`` -- called by the rollout loop at every episode start (training, evaluation,
  deployment). PETS forgets its warm-start plan here, so an evaluation episode does not start from
  the previous episode's plan. Default: nothing.
* ``on_episode_end(buffer) -> dict[str, float]`` -- after every training episode (PETS retrains its
  model here, EBNN replays episodes). Default: nothing.
* ``wants_updates: bool`` (default True) -- False for agents that learn only in ``on_episode_end``.
* ``random_warmup: bool | None`` -- act uniformly at random for the trainer's ``learning_starts``
  steps. None (default) follows ``wants_updates`` (off-policy learners warm up, episode learners
  such as EBNN do not); PETS sets True. Read it through :meth:`Agent.uses_random_warmup`.
* ``make_sampler(env, replay) -> Sampler`` -- the agent's replay choice, as SB3's
  ``replay_buffer_class``: ``replay`` (a :class:`~teachbot.buffers.ReplayRequest`) is what the user
  asked for (``her_strategy`` / ``her_k``); the default gives uniform replay or HER relabelling
  (:class:`~teachbot.agents.her.HERSampler`). An agent that owns its replay (IDK, HITL: the latest
  transition) overrides it and refuses a HER request with a ConfigError instead of ignoring it.
* ``trainer_defaults: dict`` -- TrainConfig values this agent needs by default (the user's win),
  e.g. ``{"learning_starts": 0, "batch_size": 30}``.
* ``contract_env: str`` -- the registered env the registry-wide contract tests build this agent on.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from teachbot.buffers import Batch, ReplayRequest, Sampler, UniformSampler
from teachbot.config import ConfigError
from teachbot.registry import get


@dataclasses.dataclass(frozen=True)
class NoConfig:
    """An agent with no hyperparameters."""


class Agent(ABC):
    config_cls: ClassVar[type] = NoConfig
    wants_updates: ClassVar[bool] = True
    random_warmup: ClassVar[bool | None] = None
    trainer_defaults: ClassVar[dict[str, Any]] = {}
    contract_env: ClassVar[str] = "point-reach"

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: Any, seed: int = 0):
        self.observation_space = observation_space
        self.action_space = action_space
        self.config = config
        self.seed = seed

    @abstractmethod
    def act(self, obs: Any, explore: bool) -> np.ndarray:
        """The action for one observation (no batch dimension)."""

    def reset(self) -> None:
        """A new episode starts (called by the rollout loop before ``env.reset``)."""
        return None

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

    @classmethod
    def uses_random_warmup(cls) -> bool:
        """Whether the trainer's first ``learning_starts`` steps are uniform random actions."""
        return cls.wants_updates if cls.random_warmup is None else bool(cls.random_warmup)

    def make_sampler(self, env: gym.Env, replay: ReplayRequest) -> Sampler:
        """The replay sampler for ``update`` batches: uniform, or HER when ``replay`` asks for it."""
        if replay.her_strategy == "none":
            return UniformSampler()
        from teachbot.agents.her import HERSampler

        compute_reward = getattr(env.unwrapped, "compute_reward", None)
        if compute_reward is None:
            raise ConfigError(
                f"her_strategy={replay.her_strategy!r}: HER needs a goal-conditioned env with "
                f"compute_reward(achieved, desired, info); {env.unwrapped!r} has none"
            )
        return HERSampler(compute_reward, strategy=replay.her_strategy, k=replay.her_k)


def refuse_her(agent: Agent, replay: ReplayRequest, why: str) -> None:
    """For agents that own their replay: a HER request is an error, not silently dropped."""
    if replay.her_strategy != "none":
        raise ConfigError(
            f"her_strategy={replay.her_strategy!r}: agent {type(agent).__name__} {why}; HER does not apply "
            "(leave her_strategy at 'none')"
        )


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
