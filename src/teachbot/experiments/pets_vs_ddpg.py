"""``pets-vs-ddpg``: env steps until the arm reaches random goals within 2 cm, PETS vs DDPG+HER.

Task: ``arm-reach`` with ``goal_mode=sphere`` (seed 001 Eq. 4.1 goals), 50-step episodes from
HOME, success radius ``distance_threshold = 0.02`` m for both agents (DDPG+HER's sparse reward uses
it; PETS plans on the distance itself). Both are evaluated on the same ``eval_episodes`` goals
(reset seeds ``episode_seed(seed, i, stream=1)``, as :func:`teachbot.train.evaluate`), without
exploration noise:

* ``pets``: one random warm-up episode, then model retraining after every episode and a planned
  episode (the ``realtime`` preset of :mod:`teachbot.agents.pets.presets` by default); evaluated
  every ``pets_eval_every`` episodes, up to ``pets_steps`` env steps;
* ``ddpg``: the ``ddpg`` agent with HER (``future``, k = 4) through the foundation Trainer, as
  ``her-reach`` trains it (``n_batches`` gradient steps after each episode), evaluated every
  ``ddpg_eval_every`` episodes, up to ``ddpg_steps`` env steps.

Curves: ``final_error_cm`` (mean final tool-to-goal distance over the evaluation goals) and
``success_2cm`` (fraction within 2 cm at the last step) over env steps. Scalars: ``steps_to_2cm``
(env steps at the first evaluation whose mean final error is <= 2 cm; the budget + 1 when never:
a censored value, see ``reached``), ``final_error_cm`` and ``success_2cm`` at the end of training.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register

_OPTIONS = {
    "preset": "realtime",
    "pets_steps": 1000,
    "pets_eval_every": 2,
    "ddpg_steps": 20000,
    "ddpg_eval_every": 10,
    "n_batches": 25,
    "eval_episodes": 5,
    "threshold": 0.02,
    "max_episode_steps": 50,
}


def _steps_to(steps: list[float], err_cm: list[float], budget: int, cm: float) -> tuple[float, float]:
    hit = next((s for s, e in zip(steps, err_cm) if e <= cm), None)
    return (float(hit), 1.0) if hit is not None else (float(budget + 1), 0.0)


@register(
    "experiment",
    "pets-vs-ddpg",
    description="env steps to reach random arm goals within 2 cm: PETS (CEM-MPC) vs DDPG+HER",
)
class PetsVsDdpg(Experiment):
    conditions = ("pets", "ddpg")
    lower_is_better = ("steps_to_2cm", "final_error_cm")
    default_seeds = 2

    def __init__(self, **options: Any):
        super().__init__(**options)
        unknown = set(options) - set(_OPTIONS)
        if unknown:
            raise ValueError(f"pets-vs-ddpg: unknown option(s) {sorted(unknown)}; known: {sorted(_OPTIONS)}")
        o = {**_OPTIONS, **options}
        self.preset = str(o["preset"])
        self.pets_steps, self.pets_eval_every = int(o["pets_steps"]), int(o["pets_eval_every"])
        self.ddpg_steps, self.ddpg_eval_every = int(o["ddpg_steps"]), int(o["ddpg_eval_every"])
        self.n_batches, self.eval_episodes = int(o["n_batches"]), int(o["eval_episodes"])
        self.threshold, self.T = float(o["threshold"]), int(o["max_episode_steps"])

    # -- PETS ----------------------------------------------------------------------------------------
    def _pets(self, seed: int, quick: bool) -> tuple[list[float], list[float], list[float], dict[str, Any]]:
        import torch

        from teachbot.agents.base import build_agent
        from teachbot.agents.pets.presets import PRESETS
        from teachbot.agents.pets.rollout import run_episode
        from teachbot.buffers import ReplayBuffer
        from teachbot.registry import make_env
        from teachbot.train import episode_seed

        torch.set_num_threads(1)
        T = self.T
        kw = dict(goal_mode="sphere", max_episode_steps=T, distance_threshold=self.threshold)
        env, eval_env = make_env("arm-reach", **kw), make_env("arm-reach", **kw)
        ov = dict(PRESETS[self.preset])
        if quick:
            ov.update(
                hidden=32, layers=2, population=30, elites=5, horizon=5, iterations=2, max_train_steps=100
            )
        agent = build_agent("pets", env.observation_space, env.action_space, ov, seed)
        buf = ReplayBuffer(100_000, env.observation_space, env.action_space)
        budget = 4 * T if quick else self.pets_steps
        n_eval = 2 if quick else self.eval_episodes
        steps, err, succ = [], [], []
        run_episode(env, agent, episode_seed(seed, 0), buf, random=True)
        ep = 1
        while len(buf) < budget:
            agent.on_episode_end(buf)
            run_episode(env, agent, episode_seed(seed, ep), buf)
            ep += 1
            if (ep - 1) % self.pets_eval_every == 0 or len(buf) >= budget:
                finals = [
                    run_episode(eval_env, agent, episode_seed(seed, i, stream=1)).final for i in range(n_eval)
                ]
                steps.append(float(len(buf)))
                err.append(100 * float(np.mean(finals)))
                succ.append(float(np.mean(np.array(finals) <= self.threshold)))
        return steps, err, succ, {"budget": budget, "preset": ov, "episodes": ep}

    # -- DDPG+HER ------------------------------------------------------------------------------------
    def _ddpg(
        self, seed: int, out: Path, quick: bool
    ) -> tuple[list[float], list[float], list[float], dict[str, Any]]:
        from teachbot.train import Trainer

        T = self.T
        budget = 6 * T if quick else self.ddpg_steps
        every = 2 if quick else self.ddpg_eval_every
        ov: dict[str, Any] = {
            "steps": budget,
            "seed": seed,
            "her_strategy": "future",
            "her_k": 4,
            "update_schedule": "episode",
            "train_every": 1,
            "gradient_steps": 5 if quick else self.n_batches,
            "learning_starts": T,
            "eval_every": every * T,
            "eval_episodes": 2 if quick else self.eval_episodes,
            "checkpoint_every": budget,
            "save_buffer": False,
            "progress": False,
            "env.goal_mode": "sphere",
            "env.max_episode_steps": T,
            "env.distance_threshold": self.threshold,
        }
        Trainer("arm-reach", "ddpg", out, ov).train()
        with open(out / "eval.csv") as f:
            rows = list(csv.DictReader(f))
        steps = [float(r["step"]) for r in rows]
        err = [100 * float(r["final_distance_mean"]) for r in rows]
        succ = [float(r["success_rate"]) for r in rows]
        return steps, err, succ, {"budget": budget, "gradient_steps_per_episode": ov["gradient_steps"]}

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        res = SeedResult()
        runs = {"pets": self._pets(seed, quick), "ddpg": self._ddpg(seed, out_dir / "ddpg", quick)}
        cm = 100 * self.threshold
        for cond, (steps, err, succ, info) in runs.items():
            s2, reached = _steps_to(steps, err, info["budget"], cm)
            res.curves[cond] = {"final_error_cm": Curve(steps, err), "success_2cm": Curve(steps, succ)}
            res.scalars[cond] = {
                "steps_to_2cm": s2,
                "reached": reached,
                "final_error_cm": err[-1],
                "success_2cm": succ[-1],
            }
            res.extra[cond] = info
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        rows = [
            "## Env steps to a mean final error <= 2 cm on random goals",
            "",
            "| seed | PETS steps | DDPG+HER steps | ratio DDPG/PETS |",
            "|---|---|---|---|",
        ]
        for i, r in enumerate(results):
            p, d = r.scalars["pets"], r.scalars["ddpg"]
            ps = f"{p['steps_to_2cm']:.0f}" if p["reached"] else f"> {r.extra['pets']['budget']}"
            ds = f"{d['steps_to_2cm']:.0f}" if d["reached"] else f"> {r.extra['ddpg']['budget']}"
            ratio = d["steps_to_2cm"] / p["steps_to_2cm"]
            rs = (
                f"{ratio:.1f}"
                if (p["reached"] and d["reached"])
                else (f">= {ratio:.1f}" if p["reached"] else "n/a")
            )
            rows.append(f"| {i} | {ps} | {ds} | {rs} |")
        rows.append("")
        rows.append(
            "A censored entry (> budget) means the criterion was not met within the budget; the ratio is "
            "then a lower bound."
        )
        return "\n".join(rows)
