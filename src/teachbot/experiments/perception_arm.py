"""``perception-arm``: the whole system of Teaching Real Robots (Figs 10-11) — PETS vs DDPG on ``arm-reach-image``.

Per seed, each agent is trained by :class:`teachbot.train.Trainer` on the sim arm whose state is
the embedding of the camera frame (plus joint angles) and whose reward is the latent distance to a
goal image. Reported: the latent reward over training time (training-episode returns, Teaching Real Robots
Fig. 11), and the *true* tool-to-goal error reached in noise-free evaluations (the agents never
see it).

Options (``--set``): ``model`` and ``goal_image`` (required; from ``teachbot perception train`` /
``make-demos``), ``steps`` (env steps per agent), ``eval_every``, ``eval_episodes``, ``start_mode``,
``reward`` (``distance``: r = -||y - y_goal||, the default since a diagnosis of DDPG's drift, see
docs/reproduction/teaching-real-robots.md; ``squared``: the -||.||^2 of Teaching Real Robots). The reward comes only from the images; the
true tool position is used for the evaluation numbers only, never by a learner or for selection.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.pipelines.perception_run import REWARD, column, train_one
from teachbot.registry import register


@register(
    "experiment", "perception-arm", description="PETS vs DDPG on arm-reach-image: latent reward, true error"
)
class PerceptionArm(Experiment):
    conditions = ("pets", "ddpg")
    lower_is_better = ("final_distance_m",)
    default_seeds = 2
    option_docs: ClassVar[dict[str, str] | None] = {
        "model": "perception model file (model.pt / .safetensors), required",
        "goal_image": "goal image (png/jpg), required",
        "steps": "env steps per learner (default 1500; 200 with --quick)",
        "start_mode": "arm start poses: random | home (default random)",
        "reward": "latent reward: distance -||.|| | squared -||.||^2 (the paper's)",
        "eval_every": "env steps between evaluations (default steps // 6)",
        "eval_episodes": "evaluation episodes (default 5; 3 with --quick)",
        "learning_starts": "random env steps before learning (default 250; 100 with --quick)",
    }

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        o = self.options
        if "model" not in o or "goal_image" not in o:
            raise ValueError("perception-arm needs --set model=MODEL.pt --set goal_image=GOAL.png")
        steps = int(o.get("steps", 200 if quick else 1500))
        env_kwargs = {
            "model": str(o["model"]),
            "goal_image": str(o["goal_image"]),
            "start_mode": str(o.get("start_mode", "random")),
            "reward": str(o.get("reward", REWARD)),
        }
        res = SeedResult()
        for agent in self.conditions:
            r = train_one(
                agent,
                Path(out_dir) / agent,
                seed,
                env_kwargs,
                steps,
                int(o.get("eval_every", max(steps // 6, 50))),
                int(o.get("eval_episodes", 3 if quick else 5)),
                int(o.get("learning_starts", 100 if quick else 250)),
            )
            es, ret = column(r["episodes"], "step"), column(r["episodes"], "return")
            vs, dist = column(r["evals"], "step"), column(r["evals"], "final_distance_mean")
            res.curves[agent] = {
                "episode_return": Curve(es, ret),
                "eval_final_distance_m": Curve(vs, dist),
                "eval_return": Curve(vs, column(r["evals"], "return_mean")),
            }
            res.scalars[agent] = {
                "final_distance_m": dist[-1],
                "final_eval_return": column(r["evals"], "return_mean")[-1],
                "final_success_rate": column(r["evals"], "success_rate")[-1],
                "last5_episode_return": float(np.mean(ret[-5:])),
            }
        return res
