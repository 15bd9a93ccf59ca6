"""Exploration data for the action models (Lifelong Learning Perspective, §IV: "a training corpus of ... 3,000
examples, taken from some 700 episodes ... distributed roughly equally among the seven action
model networks", gathered as a side effect of experimenting with the robot).

Random actions, many robots at once in the vectorised world; the marker moves every episode so
the models see it in all places (they are meant to be task-independent).
"""

from __future__ import annotations

import numpy as np

from teachbot.envs.nav.world import N_ACTIONS, NavBatch


def collect_exploration(
    n_examples: int,
    room: str = "A",
    marker: str = "moving",
    obstacles: int = 0,
    seed: int = 0,
    n_robots: int = 64,
    marker_choices: tuple[int, ...] | None = None,
    **world: object,
) -> dict[str, np.ndarray]:
    """``n_examples`` random-action transitions: obs, action, reward, next_obs, terminated (numpy).
    ``world``: further :class:`NavBatch` options (``obstacle_size``, ``occlusion``, ...)."""
    rng = np.random.default_rng(seed)
    batch = NavBatch(
        n_robots, room=room, marker=marker, obstacles=obstacles, marker_choices=marker_choices, **world
    )
    obs = batch.reset(seeds=[int(s) for s in rng.integers(0, 2**62, n_robots)])
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    n = episodes = 0
    while n < n_examples:
        a = rng.integers(N_ACTIONS, size=n_robots)
        nobs, r, term, trunc, _ = batch.step(a)
        for k, v in zip(out, (obs, a, r, nobs, term)):
            out[k].append(np.asarray(v))
        n += n_robots
        done = term | trunc
        episodes += int(done.sum())
        obs = batch.reset(mask=done) if done.any() else nobs
    data = {k: np.concatenate(v)[:n_examples] for k, v in out.items()}
    data["episodes"] = np.asarray(episodes)
    return data
