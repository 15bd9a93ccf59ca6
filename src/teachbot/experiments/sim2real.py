"""``sim2real``: learned policy vs analytic IK on the "real" arm (Deep RL for Robotic Manipulation §4.3 Table 4.2, §2.1.5).

Per seed, two DDPG+HER policies are trained on the nominal sim arm (sphere goals, Eq. 4.1): one
plain (``plain``) and one with dynamics randomization (``dynrand``: masses, damping, servo gain,
friction, observation noise and a 0/1-step delay re-drawn every episode, after Peng et al. [20]).
Both, and the analytic-IK baseline (``ik``: each step moves the joints half-way to IK(goal) through
the same action interface and safety layer), then try to reach ``goals`` random Eq. 4.1 points on
``arm-reach-real`` (the perturbed arm standing in for hardware) and on the sim arm. Scalars per
condition: mean final tool error on the real arm [cm], success rate (inside 4 cm) on it, the same
on sim, and the sim-to-real gap (real error - sim error). The runner Welch-tests the conditions over
seeds (``plain`` vs ``dynrand`` answers "does dynamics randomization reduce the sim-to-real error?").

The report adds Table 4.2's layout (goal point, achieved point and per-axis error of the learned
policy and of IK) for the first seed's first three goals, and mean |per-axis error| over everything.

Domain randomization (colours/lighting of rendered frames, ``env.domain_randomization``) only changes
what a camera sees; these policies observe joint angles and the goal, never pixels, so it cannot
change their behaviour and is not a condition here (it matters for image-based policies).

Options (``--set``): ``steps`` (training env steps per policy), ``n_batches`` (gradient steps per
episode), ``goals`` (>= 3), ``real_seed`` (which "real" arm), ``train_threshold`` (the sparse
reward's success radius during training, metres; default 0.02: HER's reward only asks for what the
threshold says, so a policy trained with the env's 4 cm radius stops improving at a few cm, short
of Table 4.2's 1-4 cm; evaluation always measures the true final distance), ``learned`` (which
learned policies to train, comma-separated from ``plain,dynrand``; default both: ``learned=plain``
halves the CPU of a run that asks only how accurate the plain policy is).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Experiment, SeedResult
from teachbot.experiments.her_reach import eval_rows, train_arm
from teachbot.registry import make_env, register
from teachbot.rollout import rollout

CONDITIONS = ("plain", "dynrand", "ik")
LEARNED = ("plain", "dynrand")
_LABEL = {"plain": "learned (plain)", "dynrand": "learned + DR", "ik": "IK"}


def reach_all(env: Any, policy: Any, goals: np.ndarray, seed: int) -> np.ndarray:
    """One episode towards each goal (reset seeds ``episode_seed(seed, i, stream=3)``); the final
    (true) tool positions (n, 3)."""
    out = rollout(
        env, policy, n_episodes=len(goals), seed=seed, stream=3, options=lambda i: {"goal": goals[i]}
    )
    return np.array([np.asarray(o["achieved_goal"], np.float64) for o in out.final_obs])


@register(
    "experiment",
    "sim2real",
    description="learned policy (with/without dynamics randomization) vs IK on the 'real' arm (Table 4.2)",
)
class Sim2Real(Experiment):
    conditions: ClassVar[tuple[str, ...]] = CONDITIONS
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = (
        ("plain", "dynrand"),
        ("plain", "ik"),
        ("dynrand", "ik"),
    )
    lower_is_better = ("real_error_cm", "sim_error_cm", "gap_cm")
    default_seeds = 3
    option_docs: ClassVar[dict[str, str] | None] = {
        "steps": "training env steps per policy",
        "n_batches": "gradient steps per episode",
        "goals": "random Eq. 4.1 goals tried on the real and sim arm (>= 3)",
        "real_seed": "which perturbed 'real' arm (arm-reach-real's real_seed)",
        "train_threshold": "sparse-reward success radius while training [m] (evaluation uses true distances)",
        "learned": "learned policies to train, comma-separated from plain,dynrand (default both)",
    }

    def __init__(self, **options: Any):
        super().__init__(**options)
        o = options
        # 40,000: where the plain policy met Table 4.2's <= 2 cm over 10 seeds (registered test;
        # 20,000 gave 2.56 cm)
        self.steps = int(o.get("steps", 40_000))
        self.n_batches = int(o.get("n_batches", 25))
        self.n_goals = int(o.get("goals", 10))
        self.real_seed = int(o.get("real_seed", 0))
        self.train_threshold = float(o.get("train_threshold", 0.02))
        self.T = 50
        if not (0.0 < self.train_threshold < 0.5):
            raise ValueError(
                f"sim2real: train_threshold={self.train_threshold!r}: a radius in metres in (0, 0.5)"
            )
        if self.n_goals < 3:
            raise ValueError(f"sim2real: goals={self.n_goals}: Table 4.2 needs at least 3")
        raw = o.get("learned", "plain,dynrand")  # a literal: `teachbot config show` reads it from here
        names = [x.strip() for x in (raw.split(",") if isinstance(raw, str) else list(raw))]
        bad = [x for x in names if x not in LEARNED]
        if bad or not names or len(set(names)) != len(names):
            raise ValueError(
                f"sim2real: learned={raw!r}: a comma-separated subset of {','.join(LEARNED)} "
                "without repeats (at least one)"
            )
        self.learned = tuple(c for c in LEARNED if c in names)
        # per instance: the runner's report reads these to know what to aggregate and test
        self.conditions = (*self.learned, "ik")  # type: ignore[misc]
        self.comparisons = tuple(  # type: ignore[misc]
            (a, b) for a, b in type(self).comparisons or () if a in self.conditions and b in self.conditions
        )

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        from teachbot.envs.arm.reach import sample_goal
        from teachbot.robots.arm.ik_policy import IKPolicy

        steps, nb, n_goals = (600, 10, 3) if quick else (self.steps, self.n_batches, self.n_goals)
        episodes = 10
        epochs = max(1, steps // (episodes * self.T))
        policies: dict[str, Any] = {}
        thr = {"env.distance_threshold": self.train_threshold}
        final_eval: dict[str, dict[str, float]] = {}
        extras = {"plain": thr, "dynrand": {**thr, "env.dynamics_randomization": True}}
        for cond in self.learned:
            extra = extras[cond]
            t = train_arm(out_dir / cond, seed, "sphere", epochs, episodes, nb, self.T, 10, extra=extra)
            policies[cond] = t.agent  # rollout calls act(obs, explore=False) and reset() per episode
            rows = eval_rows(out_dir / cond)
            # the training-time evaluations (10 noise-free sim episodes per epoch): is it converged?
            last = rows[-max(1, len(rows) // 4) :]
            final_eval[cond] = {
                "final_sim_eval_distance_cm": 100 * float(rows[-1]["final_distance_mean"]),
                "last_quarter_sim_eval_distance_cm": 100
                * float(np.mean([float(r["final_distance_mean"]) for r in last])),
            }
        ik = IKPolicy()
        policies["ik"] = ik
        rng = np.random.default_rng(np.random.SeedSequence([seed, 4242]))
        goals = np.array([sample_goal("sphere", rng) for _ in range(n_goals)])
        envs = {
            "real": make_env("arm-reach-real", real_seed=self.real_seed, goal_mode="sphere"),
            "sim": make_env("arm-reach", goal_mode="sphere"),
        }
        res = SeedResult()
        table: dict[str, Any] = {"goals": goals.tolist()}
        for cond, pol in policies.items():
            errs: dict[str, np.ndarray] = {}
            for where, env in envs.items():
                achieved = reach_all(env, pol, goals, seed)
                errs[where] = np.linalg.norm(goals - achieved, axis=1)
                table[f"{cond}/{where}/achieved"] = achieved.tolist()
            res.scalars[cond] = {
                "real_error_cm": 100 * float(errs["real"].mean()),
                "real_success": float((errs["real"] < 0.04).mean()),
                "real_success_2cm": float((errs["real"] < 0.02).mean()),
                "sim_error_cm": 100 * float(errs["sim"].mean()),
                "sim_success": float((errs["sim"] < 0.04).mean()),
                "gap_cm": 100 * float(errs["real"].mean() - errs["sim"].mean()),
            }
        for env in envs.values():
            env.close()
        res.extra = {
            "seed": seed,
            "table": table,
            "training_evaluations": final_eval,
            "train_threshold_m": self.train_threshold,
            "train_steps": epochs * episodes * self.T,
            "gradient_steps_per_episode": nb,
        }
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        if not results or "table" not in results[0].extra:
            return ""
        tab = results[0].extra["table"]
        goals = np.array(tab["goals"])
        s0 = results[0].extra.get("seed")  # results written before it was recorded lack it
        first = f"seed {s0}" if s0 is not None else "the first seed"

        def fmt(v: np.ndarray) -> str:
            return " ".join(f"{x:.4f}" for x in v)

        lines = [
            f"## Table 4.2 layout ({first}, first three goals, on the 'real' arm; metres; error = goal - achieved)",
            "",
            "| goal point | "
            + " | ".join(f"{_LABEL[c]} achieved | {_LABEL[c]} error" for c in self.conditions)
            + " |",
            "|---" * (1 + 2 * len(self.conditions)) + "|",
        ]
        for i in range(min(3, len(goals))):
            cells = [fmt(goals[i])]
            for cond in self.conditions:
                a = np.array(tab[f"{cond}/real/achieved"][i])
                cells += [fmt(a), fmt(goals[i] - a)]
            lines.append("| " + " | ".join(cells) + " |")
        lines += [
            "",
            "## Mean |error| per axis over all seeds and goals [cm]",
            "",
            "| condition | where | x | y | z | distance |",
            "|---|---|---|---|---|---|",
        ]
        for cond in self.conditions:
            for where in ("sim", "real"):
                d = np.concatenate(
                    [
                        np.array(r.extra["table"]["goals"])
                        - np.array(r.extra["table"][f"{cond}/{where}/achieved"])
                        for r in results
                    ]
                )
                m = 100 * np.abs(d).mean(0)
                lines.append(
                    f"| {cond} | {where} | {m[0]:.2f} | {m[1]:.2f} | {m[2]:.2f} | "
                    f"{100 * np.linalg.norm(d, axis=1).mean():.2f} |"
                )
        ex = results[0].extra
        lines += [
            "",
            f"Each policy trained for {ex.get('train_steps')} env steps on the sim arm "
            f"({ex.get('gradient_steps_per_episode')} gradient steps per 50-step episode; sparse reward "
            f"radius {100 * float(ex.get('train_threshold_m', 0.04)):.0f} cm while training). Thesis Table 4.2 "
            "(real OpenMANIPULATOR-X, 3 goals): learned policy errors 1.0-4.3 cm, IK 0.2-0.6 cm.",
            "",
            "Domain randomization (rendered colours/lighting) is not a condition: these policies never "
            "see pixels, so it cannot change what they do; it matters for image-based policies.",
        ]
        return "\n".join(lines)
