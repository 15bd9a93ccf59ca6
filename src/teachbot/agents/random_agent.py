"""``random``: uniform random actions. The baseline every learning curve should beat."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from teachbot.agents.base import Agent
from teachbot.registry import register


@register("agent", "random", description="uniform random actions (baseline)")
class RandomAgent(Agent):
    wants_updates = False

    def __init__(self, observation_space, action_space, config, seed: int = 0):
        super().__init__(observation_space, action_space, config, seed)
        self.rng = np.random.default_rng(seed)
        self.action_space.seed(seed)

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        space = self.action_space
        if isinstance(space, gym.spaces.Discrete):
            return np.asarray(self.rng.integers(space.n) + space.start)
        assert isinstance(space, gym.spaces.Box), f"random agent: unsupported action space {space}"
        return np.asarray(self.rng.uniform(space.low, space.high), dtype=space.dtype)

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
