"""``pets-vs-ddpg``: env steps until the arm reaches random goals within 2 cm, PETS vs DDPG+HER.

Task: ``arm-reach`` with ``goal_mode=sphere`` (Deep RL for Robotic Manipulation Eq. 4.1 goals), 50-step episodes from
HOME, success radius ``distance_threshold = 0.02`` m for both agents (DDPG+HER's sparse reward uses
it; PETS plans on the distance itself). Both are evaluated on the same ``eval_episodes`` goals
(reset seeds ``episode_seed(seed, i, stream=1)``, as :func:`teachbot.train.evaluate`), without
exploration noise:

* ``pets``: one random warm-up episode, then model retraining after every episode and a planned
  episode (by default the ``arm`` preset of :mod:`teachbot.agents.pets.presets`, the model
  ``configs/arm-reach-pets.toml`` ships: joint-1 frame, 3 x 128; ``--set preset=realtime`` for the
  untuned raw-state 4 x 200 model); evaluated every ``pets_eval_every`` episodes, up to
  ``pets_steps`` env steps;
* ``ddpg``: the ``ddpg`` agent with HER (``future``, k = 4) through the foundation Trainer, as
  ``her-reach`` trains it (``n_batches`` gradient steps after each episode), evaluated every
  ``ddpg_eval_every`` episodes, up to ``ddpg_steps`` env steps.

Curves: ``final_error_cm`` (mean final tool-to-goal distance over the evaluation goals) and
``success_2cm`` (fraction within 2 cm at the last step) over env steps. Scalars: ``steps_to_2cm``
(env steps at the first evaluation whose mean final error is <= 2 cm; the budget + 1 when never:
a censored value, see ``reached``), ``final_error_cm`` and ``success_2cm`` at the end of training,
``cpu_s`` / ``wall_s`` of the condition (process CPU time and wall time of its training and
evaluations).

``stop_at_criterion=1`` ends a condition's training at the first evaluation that meets the
criterion: ``steps_to_2cm`` is unchanged (it is that evaluation's step), the curves end there and
"final" then means "at that evaluation". It saves the CPU that the rest of the budget would cost.

The report adds the ratio of mean steps (DDPG+HER / PETS) with a paired percentile-bootstrap
interval over seeds, the geometric mean of the per-seed ratios with its interval, Welch's t-test on
the steps and on their logarithm, and the number of censored seeds per condition
(:func:`ratio_summary`).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register
from teachbot.stats import welch

_OPTIONS = {
    "preset": "arm",
    "pets_steps": 1000,
    "pets_eval_every": 2,
    "ddpg_steps": 20000,
    "ddpg_eval_every": 10,
    "n_batches": 25,
    "eval_episodes": 5,
    "threshold": 0.02,
    "max_episode_steps": 50,
    "stop_at_criterion": 0,
}


def _steps_to(steps: list[float], err_cm: list[float], budget: int, cm: float) -> tuple[float, float]:
    hit = next((s for s, e in zip(steps, err_cm) if e <= cm), None)
    return (float(hit), 1.0) if hit is not None else (float(budget + 1), 0.0)


def stop_at_trainer(stop_cm: float | None, *args: Any, **kwargs: Any) -> Any:
    """The foundation Trainer, stopped (as a SIGTERM would: finish the episode, checkpoint) at the
    first evaluation whose mean final distance is <= ``stop_cm`` cm (None: never)."""
    from teachbot.train import Trainer

    class _StopAtTrainer(Trainer):
        def run_eval(self, tb: Any) -> dict[str, Any]:
            res = super().run_eval(tb)
            d = res.get("final_distance_mean")
            if stop_cm is not None and d is not None and 100 * float(d) <= stop_cm:
                self.request_stop()
            return res

    return _StopAtTrainer(*args, **kwargs)


def ratio_summary(
    pets: np.ndarray, ddpg: np.ndarray, n_resamples: int = 10_000, seed: int = 0, level: float = 0.95
) -> dict[str, Any]:
    """Ratio of mean env steps (``ddpg`` / ``pets``, per-seed values paired by index) with a paired
    percentile bootstrap over seeds, the geometric mean of per-seed ratios with its interval, and
    Welch's t-test on the steps and on log10 steps. Censored values enter as given (the caller's
    budget + 1)."""
    p, d = np.asarray(pets, float), np.asarray(ddpg, float)
    if p.shape != d.shape or p.ndim != 1 or len(p) < 1:
        raise ValueError(f"ratio_summary: need two equal-length 1-d arrays, got shapes {p.shape}, {d.shape}")
    if np.any(p <= 0) or np.any(d <= 0):
        raise ValueError("ratio_summary: steps must be > 0")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(p), size=(n_resamples, len(p)))
    r_boot = d[idx].mean(1) / p[idx].mean(1)
    lr = np.log(d / p)
    g_boot = np.exp(lr[idx].mean(1))
    a = (1 - level) / 2
    w, wl = welch(d, p), welch(np.log10(d), np.log10(p))
    return {
        "n": len(p),
        "mean_pets": float(p.mean()),
        "mean_ddpg": float(d.mean()),
        "ratio_of_means": float(d.mean() / p.mean()),
        "ratio_of_means_ci": [float(np.quantile(r_boot, a)), float(np.quantile(r_boot, 1 - a))],
        "geomean_ratio": float(np.exp(lr.mean())),
        "geomean_ratio_ci": [float(np.quantile(g_boot, a)), float(np.quantile(g_boot, 1 - a))],
        "per_seed_ratio": [float(x) for x in d / p],
        "welch_steps": {"t": w.t, "df": w.df, "p": w.p, "note": w.note},
        "welch_log10_steps": {"t": wl.t, "df": wl.df, "p": wl.p, "note": wl.note},
        "bootstrap": {"resamples": n_resamples, "seed": seed, "level": level, "paired": True},
    }


@register(
    "experiment",
    "pets-vs-ddpg",
    description="env steps to reach random arm goals within 2 cm: PETS (CEM-MPC) vs DDPG+HER",
)
class PetsVsDdpg(Experiment):
    conditions = ("pets", "ddpg")
    lower_is_better = ("steps_to_2cm", "final_error_cm")
    default_seeds = 2
    option_docs: ClassVar[dict[str, str] | None] = {
        "preset": "PETS preset (teachbot.agents.pets.presets): arm (the shipped tuned model) | realtime | paper",
        "pets_steps": "PETS env-step budget",
        "pets_eval_every": "PETS episodes between evaluations",
        "ddpg_steps": "DDPG+HER env-step budget",
        "ddpg_eval_every": "DDPG episodes between evaluations",
        "n_batches": "DDPG gradient steps after each episode",
        "eval_episodes": "evaluation goals (the same for both agents)",
        "threshold": "success radius [m] for both agents (distance_threshold)",
        "max_episode_steps": "steps per episode",
        "stop_at_criterion": "1: end a condition at its first evaluation with mean final error <= threshold",
    }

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
        flag = {"0": False, "1": True, "false": False, "true": True}.get(str(o["stop_at_criterion"]).lower())
        if flag is None:  # --set gives strings ("1"), Python callers ints or bools
            raise ValueError(f"pets-vs-ddpg: stop_at_criterion={o['stop_at_criterion']!r}; 0 or 1")
        self.stop = flag
        from teachbot.agents.pets.presets import PRESETS

        if self.preset not in PRESETS:
            raise ValueError(f"pets-vs-ddpg: preset={self.preset!r}; one of {', '.join(PRESETS)}")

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
                if self.stop and err[-1] <= 100 * self.threshold:
                    break
        return steps, err, succ, {"budget": budget, "preset": ov, "episodes": ep}

    # -- DDPG+HER ------------------------------------------------------------------------------------
    def _ddpg(
        self, seed: int, out: Path, quick: bool
    ) -> tuple[list[float], list[float], list[float], dict[str, Any]]:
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
        stop_cm = 100 * self.threshold if self.stop else None
        stop_at_trainer(stop_cm, "arm-reach", "ddpg", out, ov).train()
        with open(out / "eval.csv") as f:
            rows = list(csv.DictReader(f))
        steps = [float(r["step"]) for r in rows]
        err = [100 * float(r["final_distance_mean"]) for r in rows]
        succ = [float(r["success_rate"]) for r in rows]
        return steps, err, succ, {"budget": budget, "gradient_steps_per_episode": ov["gradient_steps"]}

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        res = SeedResult()
        runs, cost = {}, {}
        for cond in self.conditions:
            c0, w0 = time.process_time(), time.perf_counter()
            runs[cond] = (
                self._pets(seed, quick) if cond == "pets" else self._ddpg(seed, out_dir / "ddpg", quick)
            )
            cost[cond] = (time.process_time() - c0, time.perf_counter() - w0)
        cm = 100 * self.threshold
        for cond, (steps, err, succ, info) in runs.items():
            s2, reached = _steps_to(steps, err, info["budget"], cm)
            res.curves[cond] = {"final_error_cm": Curve(steps, err), "success_2cm": Curve(steps, succ)}
            res.scalars[cond] = {
                "steps_to_2cm": s2,
                "reached": reached,
                "final_error_cm": err[-1],
                "success_2cm": succ[-1],
                "cpu_s": cost[cond][0],
                "wall_s": cost[cond][1],
            }
            res.extra[cond] = {**info, "stopped_at_criterion": bool(self.stop and reached)}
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
        if results:
            sp = np.array([r.scalars["pets"]["steps_to_2cm"] for r in results])
            sd = np.array([r.scalars["ddpg"]["steps_to_2cm"] for r in results])
            cp = sum(1 for r in results if not r.scalars["pets"]["reached"])
            cd = sum(1 for r in results if not r.scalars["ddpg"]["reached"])
            s = ratio_summary(sp, sd)
            lo, hi = s["ratio_of_means_ci"]
            glo, ghi = s["geomean_ratio_ci"]
            cpu = {c: sum(r.scalars[c].get("cpu_s", float("nan")) for r in results) for c in self.conditions}
            rows += [
                "",
                f"Mean steps (censored entered as budget + 1): PETS {s['mean_pets']:.0f} ({cp} of {len(sp)} "
                f"censored), DDPG+HER {s['mean_ddpg']:.0f} ({cd} of {len(sd)} censored).",
                f"Ratio of means DDPG+HER / PETS: {s['ratio_of_means']:.2f} (95 % paired bootstrap "
                f"{lo:.2f}-{hi:.2f}); geometric mean of per-seed ratios {s['geomean_ratio']:.2f} "
                f"({glo:.2f}-{ghi:.2f}).",
                (
                    f"Welch t on steps: t = {s['welch_steps']['t']:.2f}, df {s['welch_steps']['df']:.1f}, "
                    f"p = {s['welch_steps']['p']:.2g}; on log10 steps: p = {s['welch_log10_steps']['p']:.2g}."
                    if not s["welch_steps"]["note"]
                    else f"Welch t: {s['welch_steps']['note']}."
                ),
                f"CPU: PETS {cpu['pets']:.0f} s, DDPG+HER {cpu['ddpg']:.0f} s over all seeds.",
            ]
        return "\n".join(rows)
