"""Episodes and step-response metrics of the PETS experiments (on :func:`teachbot.rollout.rollout`).

The presets moved to :mod:`teachbot.agents.pets.presets` (re-exported here for older imports).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teachbot.agents.pets.presets import PAPER, PRESETS, REALTIME
from teachbot.buffers import ReplayBuffer
from teachbot.rollout import Callback, FunctionPolicy, Step, rollout

__all__ = ["PAPER", "PRESETS", "REALTIME", "Episode", "run_episode", "step_response"]


@dataclass
class Episode:
    """One episode: distance[t] and tool[t] for t = 0..T (t = 0 is the reset state)."""

    distance: np.ndarray
    tool: np.ndarray
    goal: np.ndarray
    returns: float

    @property
    def final(self) -> float:
        return float(self.distance[-1])


class _Trace(Callback):
    """Records the tool-to-goal distance and the tool position; stores transitions in ``buffer``."""

    def __init__(self, buffer: ReplayBuffer | None):
        self.buffer = buffer
        self.dist: list[float] = []
        self.tool: list[np.ndarray] = []
        self.goal = np.zeros(3)

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        self.dist = [float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))]
        self.tool = [np.asarray(obs["achieved_goal"], float).copy()]
        self.goal = np.asarray(obs["desired_goal"], float)

    def on_step(self, step: Step) -> None:
        if self.buffer is not None:
            self.buffer.add(
                step.obs, step.action, step.reward, step.next_obs, step.terminated, step.truncated
            )
        self.dist.append(float(step.info["distance"]))
        self.tool.append(np.asarray(step.next_obs["achieved_goal"], float).copy())
        self.goal = np.asarray(step.next_obs["desired_goal"], float)


def run_episode(
    env: Any,
    agent: Any,
    seed: int,
    buffer: ReplayBuffer | None = None,
    random: bool = False,
    options: dict[str, Any] | None = None,
) -> Episode:
    """Roll out one episode (``random``: uniform actions, the warm-up); store it in ``buffer``.

    The agent's ``reset()`` runs at the episode start (the rollout loop calls it), so a planned
    episode never starts from the previous episode's plan.
    """
    policy: Any = agent
    if random:
        rng = np.random.default_rng(seed)
        sp = env.action_space
        policy = FunctionPolicy(lambda obs: rng.uniform(sp.low, sp.high).astype(sp.dtype))
    trace = _Trace(buffer)
    res = rollout(env, policy, seeds=[seed], options=options, explore=True, callbacks=[trace])
    return Episode(np.array(trace.dist), np.array(trace.tool), trace.goal, res.returns[0])


def step_response(ep: Episode, band: float = 0.02) -> dict[str, float]:
    """Step-response figures of one reaching episode (Teaching Real Robots Fig. 9).

    * ``final_error``: tool-to-goal distance at the last step [m];
    * ``overshoot``: how far the tool went *past* the goal along the start->goal line [m]:
      ``max(0, max_t (p_t - p_0) . u - |g - p_0|)`` with u the unit start->goal direction;
    * ``settling_steps``: first step after which the distance stays within ``band`` to the end
      (the episode length + 1 when it never settles: a censored value, see ``settled``).
    """
    p0, g = ep.tool[0], ep.goal
    span = float(np.linalg.norm(g - p0))
    u = (g - p0) / max(span, 1e-9)
    progress = (ep.tool - p0) @ u
    overshoot = max(0.0, float(progress.max()) - span)
    inside = ep.distance <= band
    T = len(ep.distance) - 1
    outside = np.flatnonzero(~inside)
    settle = 0 if outside.size == 0 else int(outside[-1]) + 1
    settled = settle <= T
    return {
        "final_error": ep.final,
        "overshoot": overshoot,
        "settling_steps": float(settle if settled else T + 1),
        "settled": float(settled),
    }
