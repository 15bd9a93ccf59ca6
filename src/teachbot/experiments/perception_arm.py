"""``perception-arm``: the whole system of seed 000 (Figs 10-11) — PETS vs DDPG on ``arm-reach-image``.

Per seed, each agent is trained by :class:`teachbot.train.Trainer` on the sim arm whose state is
the embedding of the camera frame (plus joint angles) and whose reward is the latent distance to a
goal image. Reported: the latent reward over training time (training-episode returns, seed 000
Fig. 11), and the *true* tool-to-goal error reached in noise-free evaluations (the agents never
see it).

Options (``--set``): ``model`` and ``goal_image`` (required; from ``teachbot perception train`` /
``make-demos``), ``steps`` (env steps per agent), ``eval_every``, ``eval_episodes``, ``start_mode``,
``reward`` (``distance``: r = -||y - y_goal||, the default since issue 12's diagnosis, see
docs/perception.md; ``squared``: seed 000's -||.||^2). The reward comes only from the images; the
true tool position is used for the evaluation numbers only, never by a learner or for selection.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register

#: CPU-sized PETS: the PETS paper's reacher settings (population 400 x 20 particles x horizon 25 x 5 CEM
#: iterations, 4 x 200 hidden) cost ~300 GFLOP per env step (multiply-add = 2); these ~0.7 GFLOP.
PETS_CPU = {
    "hidden": 64,
    "layers": 3,
    "population": 100,
    "elites": 10,
    "particles": 5,
    "horizon": 15,
    "iterations": 3,
    "max_epochs": 100,
    "max_train_steps": 2000,
    "threads": 1,
}
#: ``pets-head`` (issue 12, round 3): the CPU planner above, the ensemble on the 8 joint values only
#: (joint 1 not a dynamics input: ``state_frame=arm_yaw``) and the cost ||head(q) - y(x_goal)|| of a
#: head from the 4 joint angles to the image embedding, refitted after every episode
#: (:mod:`teachbot.agents.pets.latent_head`).
PETS_HEAD_CPU = {**PETS_CPU, "state_frame": "arm_yaw", "head_inputs": 4}
#: DDPG: rewards are in [-4, 0] per step (not Fetch's {-1, 0}), so no target clipping to [-1/(1-gamma), 0].
#: action_l2 0.1 (Fetch's 1.0 is sized for rewards of -1 per step; near the goal the latent reward is
#: ~0.2 per step, and holding the arm against gravity needs a steady small action: issue 12 diagnosis)
DDPG_CPU = {"clip_target": "false", "hidden": "(128,128)", "threads": 1, "action_l2": 0.1}


#: The latent reward of the perception-arm runs (issue 12: the squared reward is flat at the goal).
REWARD = "distance"


def agent_overrides(agent: str) -> dict[str, Any]:
    presets: dict[str, dict[str, Any]] = {"pets": PETS_CPU, "pets-head": PETS_HEAD_CPU}
    src = presets.get(agent, DDPG_CPU)
    return {f"agent.{k}": v for k, v in src.items()}


def train_one(
    agent: str,
    out: Path,
    seed: int,
    env_kwargs: dict[str, Any],
    steps: int,
    eval_every: int,
    eval_episodes: int,
    learning_starts: int,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train one agent; returns the episode/eval CSV rows and (still open) ``env``, ``eval_env``
    and ``agent`` when ``extra`` is given (the caller closes them), else closes the envs.
    ``extra``: more Trainer overrides (``agent.KEY`` for the agent), applied last."""
    from teachbot.train import Trainer

    ov: dict[str, Any] = {
        "steps": steps,
        "seed": seed,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "learning_starts": learning_starts,
        "progress": False,
        "checkpoint_every": steps,
        "save_buffer": False,
        **agent_overrides(agent),
    }
    if agent == "ddpg":
        ov.update({"batch_size": 128, "train_every": 1, "gradient_steps": 1, "her_strategy": "future"})
    ov.update(extra or {})
    t = Trainer("arm-reach-image", agent, out, ov, env_kwargs)
    t.train()
    eps, evs = t.run.csv("episodes").rows(), t.run.csv("eval").rows()
    if extra is None:
        t.env.close()
        t.eval_env.close()
        return {"episodes": eps, "evals": evs}
    return {"episodes": eps, "evals": evs, "env": t.env, "eval_env": t.eval_env, "agent": t.agent}


def _col(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) if r.get(key, "") not in ("", None) else float("nan") for r in rows]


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
        "reward": "latent reward: distance -||.|| (default, issue 12) | squared -||.||^2 (seed 000)",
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
            es, ret = _col(r["episodes"], "step"), _col(r["episodes"], "return")
            vs, dist = _col(r["evals"], "step"), _col(r["evals"], "final_distance_mean")
            res.curves[agent] = {
                "episode_return": Curve(es, ret),
                "eval_final_distance_m": Curve(vs, dist),
                "eval_return": Curve(vs, _col(r["evals"], "return_mean")),
            }
            res.scalars[agent] = {
                "final_distance_m": dist[-1],
                "final_eval_return": _col(r["evals"], "return_mean")[-1],
                "final_success_rate": _col(r["evals"], "success_rate")[-1],
                "last5_episode_return": float(np.mean(ret[-5:])),
            }
        return res
