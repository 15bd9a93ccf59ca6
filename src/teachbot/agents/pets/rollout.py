"""Episodes, presets and step-response metrics shared by the PETS experiments and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from teachbot.buffers import ReplayBuffer

#: the 10 Hz preset (= the agent's defaults): one particle per member, H = 10, 100 x 3 CEM samples
#: (<= 100 ms per action on one unloaded core of the project's machines; see docs/pets.md)
REALTIME: dict[str, Any] = {
    "particles": 5,
    "horizon": 10,
    "population": 100,
    "elites": 10,
    "iterations": 3,
    "max_train_steps": 300,
    "threads": 1,
}
#: PETS' reacher planner: 20 particles (TS-inf), H = 25, CEM 400 / 40 elites x 5 iterations
PAPER: dict[str, Any] = {
    "particles": 20,
    "horizon": 25,
    "population": 400,
    "elites": 40,
    "iterations": 5,
    "max_train_steps": 300,
    "threads": 1,
}
PRESETS = {"realtime": REALTIME, "paper": PAPER}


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


def run_episode(
    env: Any,
    agent: Any,
    seed: int,
    buffer: ReplayBuffer | None = None,
    random: bool = False,
    options: dict[str, Any] | None = None,
) -> Episode:
    """Roll out one episode (``random``: uniform actions, the warm-up); store it in ``buffer``."""
    obs, _ = env.reset(seed=seed, options=options)
    rng = np.random.default_rng(seed)
    if hasattr(agent, "reset_plan"):
        agent.reset_plan()
    dist = [float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))]
    tool = [np.asarray(obs["achieved_goal"], float).copy()]
    ret, done = 0.0, False
    while not done:
        sp = env.action_space
        a = rng.uniform(sp.low, sp.high).astype(sp.dtype) if random else agent.act(obs, explore=True)
        nobs, r, term, trunc, info = env.step(a)
        if buffer is not None:
            buffer.add(obs, a, float(r), nobs, term, trunc)
        obs, done, ret = nobs, term or trunc, ret + float(r)
        dist.append(float(info["distance"]))
        tool.append(np.asarray(obs["achieved_goal"], float).copy())
    return Episode(np.array(dist), np.array(tool), np.asarray(obs["desired_goal"], float), ret)


def step_response(ep: Episode, band: float = 0.02) -> dict[str, float]:
    """Step-response figures of one reaching episode (seed 000 Fig. 9).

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
