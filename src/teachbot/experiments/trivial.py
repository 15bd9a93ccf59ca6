"""``trivial``: the foundation's smoke experiment. Random vs a greedy controller on point-reach.

It exercises the experiment runner end to end (Ray, aggregation, Welch test) in seconds, and is a
real comparison: the greedy controller (step straight at the goal) should succeed far more often.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np

from teachbot.envs.point import make_point_reach
from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register
from teachbot.rollout import FunctionPolicy, rollout


@register(
    "experiment", "trivial", description="random vs greedy controller on point-reach (runner smoke test)"
)
class Trivial(Experiment):
    conditions = ("random", "greedy")
    option_docs: ClassVar[dict[str, str] | None] = {}  # reads no options

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        episodes = 10 if quick else 50
        rng = np.random.default_rng(seed)
        res = SeedResult()
        for cond in self.conditions:
            env = make_point_reach()
            if cond == "random":
                policy = FunctionPolicy(lambda obs: rng.uniform(-1, 1, 2))
            else:  # step straight at the goal
                policy = FunctionPolicy(
                    lambda obs: np.clip((obs["desired_goal"] - obs["achieved_goal"]) / 0.2, -1, 1)
                )
            out = rollout(env, policy, n_episodes=episodes, seed=seed, stream=0)
            succ = out.success()
            res.curves[cond] = {
                "success": Curve(
                    list(range(1, episodes + 1)), list(np.cumsum(succ) / np.arange(1, episodes + 1))
                )
            }
            res.scalars[cond] = {"success_rate": float(np.mean(succ))}
        return res
