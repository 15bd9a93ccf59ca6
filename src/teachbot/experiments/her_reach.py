"""``her-reach``: DDPG+HER on the arm's fixed, front and sphere goals (Deep RL for Robotic Manipulation §4.2, Figs 4.6-4.8).

The thesis's procedure: ``epochs`` epochs of ``episodes`` training episodes (30 x 30; 30 x 60 for
the sphere task), and after each epoch noise-free evaluation episodes (4 for the fixed goal, where
every evaluation episode is the same, 20 otherwise). Plotted per epoch (mean +- 95 % CI over seeds):

* ``success_rate``: fraction of evaluation episodes ending inside the 4 cm sphere (Fig. b panels);
* ``average_reward``: mean per-step reward of the evaluation episodes, -1 outside / 0 inside, which
  shows how *fast* the tool gets there (Fig. a panels).

Training goes through the foundation Trainer (``update_schedule=episode``: ``n_batches`` gradient
steps after every episode; HER ``future``, k = 4; Table 4.1 hyperparameters as the ``ddpg`` agent's
defaults). Options (``--set key=value``): ``epochs``, ``episodes`` (per epoch; the sphere task gets
``sphere_factor`` x as many), ``n_batches``, ``max_episode_steps``, ``eval_episodes``.
The default budget is smaller than the thesis's (see ``docs/reproduction/deep-rl-robotic-manipulation.md`` for what the thesis's budget gives).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register

CONDITIONS = ("fixed", "front", "sphere")


def eval_rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "eval.csv") as f:
        return list(csv.DictReader(f))


def train_arm(
    out: Path,
    seed: int,
    goal_mode: str,
    epochs: int,
    episodes: int,
    n_batches: int,
    T: int,
    eval_episodes: int,
    env: str = "arm-reach",
    extra: dict[str, Any] | None = None,
) -> Any:
    """Train DDPG+HER on ``env`` for epochs x episodes episodes, evaluating after every epoch."""
    from teachbot.train import Trainer

    ov: dict[str, Any] = {
        "steps": epochs * episodes * T,
        "seed": seed,
        "her_strategy": "future",
        "her_k": 4,
        "update_schedule": "episode",
        "train_every": 1,
        "gradient_steps": n_batches,
        "learning_starts": T,
        "eval_every": episodes * T,
        "eval_episodes": eval_episodes,
        "checkpoint_every": epochs * episodes * T,
        "save_buffer": False,
        "progress": False,
        "env.goal_mode": goal_mode,
        "env.max_episode_steps": T,
        **(extra or {}),
    }
    t = Trainer(env, "ddpg", out, ov)
    t.train()
    return t


@register(
    "experiment", "her-reach", description="DDPG+HER on the arm: fixed / front / sphere goals (Figs 4.6-4.8)"
)
class HerReach(Experiment):
    conditions = CONDITIONS
    comparisons = (("fixed", "front"), ("front", "sphere"))
    default_seeds = 3
    option_docs: ClassVar[dict[str, str] | None] = {
        "epochs": "training epochs (each followed by noise-free evaluation episodes)",
        "episodes": "training episodes per epoch (the sphere task gets sphere_factor x as many)",
        "sphere_factor": "how many times more episodes per epoch the sphere task gets",
        "n_batches": "gradient steps after every episode",
        "max_episode_steps": "steps per episode",
        "eval_episodes": "evaluation episodes after each epoch (the fixed goal always uses 4)",
    }

    def __init__(self, **options: Any):
        super().__init__(**options)
        o = options
        self.epochs = int(o.get("epochs", 20))
        self.episodes = int(o.get("episodes", 10))
        self.sphere_factor = int(o.get("sphere_factor", 2))
        self.n_batches = int(o.get("n_batches", 25))
        self.T = int(o.get("max_episode_steps", 50))
        self.eval_episodes = int(o.get("eval_episodes", 20))

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        # quick: a small budget for what the user did not set (--set options still win)
        given = self.options

        def q(key: str, small: int, full: int) -> int:
            return small if quick and key not in given else full

        epochs, episodes = q("epochs", 3, self.epochs), q("episodes", 4, self.episodes)
        nb, n_eval_random = q("n_batches", 10, self.n_batches), q("eval_episodes", 5, self.eval_episodes)
        res = SeedResult()
        for cond in self.conditions:
            eps = episodes * (self.sphere_factor if cond == "sphere" else 1)
            n_eval = 4 if cond == "fixed" else n_eval_random  # fixed: all evals identical
            train_arm(out_dir / cond, seed, cond, epochs, eps, nb, self.T, n_eval)
            rows = eval_rows(out_dir / cond)
            epoch = [float(i + 1) for i in range(len(rows))]
            succ = [float(r["success_rate"]) for r in rows]
            avg_r = [float(r["return_mean"]) / self.T for r in rows]
            dist = [float(r.get("final_distance_mean") or np.nan) for r in rows]
            res.curves[cond] = {"success_rate": Curve(epoch, succ), "average_reward": Curve(epoch, avg_r)}
            last = max(1, len(succ) // 4)
            first90 = next((e for e, s in zip(epoch, succ) if s >= 0.9), float("nan"))
            res.scalars[cond] = {
                "final_success_rate": succ[-1],
                "success_last_quarter": float(np.mean(succ[-last:])),
                "final_average_reward": avg_r[-1],
                "final_distance_cm": 100 * dist[-1],
                "first_epoch_success_ge_0.9": first90,
            }
            res.extra[cond] = {
                "env_steps_per_epoch": eps * self.T,
                "episodes_per_epoch": eps,
                "gradient_steps_per_episode": nb,
                "eval_episodes": n_eval,
            }
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        ex = results[0].extra if results else {}
        lines = [
            "## Procedure",
            "",
            "| task | epochs | episodes/epoch | env steps/epoch | gradient steps/episode | eval episodes |",
            "|---|---|---|---|---|---|",
        ]
        for c in self.conditions:
            e = ex.get(c, {})
            n_ep = len(results[0].curves.get(c, {}).get("success_rate", Curve([], [])).x) if results else 0
            lines.append(
                f"| {c} | {n_ep} | {e.get('episodes_per_epoch')} | {e.get('env_steps_per_epoch')} | "
                f"{e.get('gradient_steps_per_episode')} | {e.get('eval_episodes')} |"
            )
        lines += [
            "",
            "x axis of the curves: epoch. `average_reward` is the mean per-step reward of the evaluation "
            "episodes (-1 outside the 4 cm sphere, 0 inside), as in Figs 4.6a-4.8a; `success_rate` is "
            "the fraction ending inside (Figs 4.6b-4.8b). Thesis (Gazebo, 30 epochs x 30 episodes, sphere 30 x 60): "
            "fixed goal: success 1.0 in every epoch after epoch 10; front: needs all 30 epochs to get close "
            "to FetchReach's 1.0 (§5.2); sphere: no figure given in the text.",
        ]
        return "\n".join(lines)
