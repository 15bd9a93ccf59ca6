"""Benchmark (Teaching Real Robots Figs 10-11): the arm trained from images, DDPG+HER vs PETS.

First pre-registration (issue 12, last session, written before its runs; result: DDPG median
success 0.0 at 3,000 steps, MISSED; PETS not run to its budget; now in
``benchmarks/results/perception_arm_squared.json``):

* Perception: ``teach``'s default, chosen on the ``poses`` score before these runs: the shipped
  pre-trained base's pose layer (``base=arm, head=pose``, 9 values, unnormalised; bench_perception
  approach ``kp_pose``), checked on the default demo set (15 sim demos x 100 frames, make-demos
  seed 0); goal image = that set's ``goal.png`` (goal (0.17, 0, 0.17) m).
* Learners: DDPG+HER for 3,000 env steps and PETS for 1,500 env steps on ``arm-reach-image``
  (random starts, 50-step episodes, the first 250 steps random), settings of
  :mod:`teachbot.experiments.perception_arm` (DDPG: batch 128, 1 gradient step per env step,
  HER future; PETS: the CPU preset, horizon 15). Seeds **0, 1, 2, 3, 4** for each learner.
* Metric: success = fraction of 10 noise-free evaluation episodes (fixed reset seeds) whose true
  final tool-goal distance is <= 4 cm, at the last evaluation (evaluations every 1,000 DDPG / 500
  PETS env steps); also the mean final distance.
* Statistics: per learner the median over the 5 seeds with the distribution-free order-statistic
  interval [min, max] of 5 values (coverage 1 - 2 * 0.5^5 = 93.75 % for the median); DDPG vs PETS
  by a two-sided Mann-Whitney U test on the 5 + 5 final success rates.
* Target: median success >= 0.8 for each learner.

Second pre-registration (issue 12, this session; written and committed BEFORE the runs it
describes). Changes against the first, each chosen by a diagnosis on seeds 10 and 11 (and, for
the reward, last session's seeds 0 and 2), never on new runs of the test seeds:

* Perception: the shipped base re-pre-trained with the new ``teachbot perception pretrain``
  defaults (8,000 randomized poses, 3,000 Adam steps; poses rho 0.902, near-goal pairs 0.729
  against 0.622 before); embedding still ``base=arm, head=pose``; the same demos and goal image.
* Reward r = -||y(x) - y(x_goal)|| (``arm-reach-image`` ``reward=distance``) instead of -||.||^2.
* DDPG: ``action_l2`` = 0.1 (was 1.0; ``pipelines.perception_run.DDPG_CPU``); evaluations every 500 env
  steps (was 1,000); everything else unchanged (batch 128, 1 gradient step per env step, HER future,
  (128, 128) networks). PETS: unchanged (CPU preset, horizon 15, 1,500 env steps, evaluations
  every 500); its cost is the Euclidean latent distance, unaffected by the reward change.
* Seeds **0, 1, 2, 3, 4** per learner; 10 noise-free evaluation episodes with fixed reset seeds.
* Primary metric (DDPG and PETS): success of the policy chosen by **latent return**: the
  evaluation (at <= the budget) whose mean noise-free latent return was highest; its true success
  rate (episodes ending <= 4 cm from the true goal). The choice uses no true-state information;
  the true success of the same evaluation episodes is then read off (a small optimistic bias from
  choosing on the same episodes, disclosed). Co-reported: success at the last evaluation (the first
  pre-registration's metric).
* Statistics and target as in the first: median over the 5 seeds, [min, max] interval (93.75 %),
  Mann-Whitney U DDPG vs PETS; target median >= 0.8 for each learner.
* Reproduce: ``python benchmarks/bench_perception_arm.py --model runs/i12b/ship/model.pt
  --goal-image runs/i12/demos/goal.png --learners ddpg --out runs/i12b/final`` (model =
  ``build_model(default_embedding())`` saved; goal = ``make-demos --n 15 --frames 100`` seed 0).

Third pre-registration (issue 12, round 3: PETS only; written and committed BEFORE the runs on the
test seeds it describes; tuning used seeds 10 and 11 only):

* Learner ``pets-head`` (:mod:`teachbot.agents.pets.latent_head`, settings
  ``pipelines.perception_run.PETS_HEAD_CPU``): the same CPU planner as round 2's PETS (population 100, 5
  particles TS-inf, horizon 15, 3 CEM iterations, 10 elites, ensemble 5 x 3 x 64, <= 2,000 model
  steps per retraining), but the ensemble models the 8 joint values only (joint 1's angle not a
  dynamics input, ``state_frame=arm_yaw``) and the per-step cost is ||head(q) - y(x_goal)||: a
  tanh MLP 4 -> 64 -> 64 -> 9 from the 4 joint angles to the image embedding, refitted
  (warm-started) after every episode with 100 Adam steps (lr 3e-3, batch 256) on every (joint
  angles, embedding of the camera frame) pair seen so far. The goal and every regression target
  come only from images; the joint angles are proprioception; no true tool position is used.
* Perception, goal image, env and reward as the second pre-registration (round-2 shipped base,
  ``kp_pose``; ``goal.png`` of ``make-demos`` seed 0, goal (0.17, 0, 0.17) m; random starts; 50-step
  episodes; the first 250 steps random).
* Budget 1,500 env steps; evaluations at 750 and 1,500 env steps (10 noise-free episodes, fixed
  reset seeds; two evaluations instead of round 2's three: every evaluation step is a CEM plan, and
  the three of the tuning runs cost half of a run's CPU). Seeds **0, 1, 2, 3, 4**, one run at a time.
* Metrics (success = fraction of the 10 episodes ending <= 4 cm from the true goal): primary =
  round 2's, the evaluation (of the two) with the highest latent return; co-reported with the
  same target = success at the last (1,500-step) evaluation. Median over the 5 seeds with the
  [min, max] interval (93.75 %); target median >= 0.8, each metric judged on its own. Descriptive:
  Mann-Whitney U against round 2's PETS (``perception_arm.json``) on the same metric.
* Tuning (seeds 10, 11; ``perception_arm_round3_tune*.json``; evaluations every 500): seed 10 with a
  full-batch head (the only other difference) gave success 0.8 / 1.0 / 0.7 at 500 / 1,000 / 1,500
  (latent-selected 1.0; 374 s CPU); the head batch was then cut to 256 for CPU; seed 11: 0.6 / 0.7
  at 500 / 1,000 (stopped at ~1,050 steps for wall time, no 1,500-step evaluation; 272 s CPU).
  No other setting was tried (no CPU left for a horizon or ensemble sweep).
* Reproduce: ``python benchmarks/bench_perception_arm.py --model runs/i12c/model.pt --goal-image
  runs/i12c/demos/goal.png --learners pets-head --out runs/i12c/final --tag round3`` (model =
  ``build_model(default_embedding())`` saved; goal = ``make-demos`` seed 0).

Fourth pre-registration (issue 12, round 4, pets-head only): ``docs/prereg/issue12_pets_head_round4.md``
(commit ``2356cbe``, before its test runs): pets-head with 3 heads 4 -> 32 -> 32 -> 9 and the cost
mean head distance + 1.0 x the heads' spread (now pets-head's defaults), the round-3 protocol;
results ``benchmarks/results/perception_arm_round4.json`` (per evaluation episode in
``eval_per_episode``).

    python benchmarks/bench_perception_arm.py --workers 2        # full: trains the perception model too
    python benchmarks/bench_perception_arm.py --smoke            # CI: untrained model, 60 steps, 1 seed

Per-seed results are kept in ``<out>/<learner>_s<seed>.json`` (a rerun skips finished seeds);
the summary goes to benchmarks/results/perception_arm.json and ``<out>/fig11.png``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.io import atomic_write_json

SEEDS = (0, 1, 2, 3, 4)
STEPS = {"ddpg": 3000, "pets": 1500, "pets-head": 1500}
# second pre-registration: every 500 (DDPG was 1,000); third (pets-head): at 750 and 1,500
EVAL_EVERY = {"ddpg": 500, "pets": 500, "pets-head": 750}
REWARD = "distance"  # second pre-registration (the first: "squared")
DDPG_EXTRA: dict[str, Any] = {}
PETS_EXTRA: dict[str, Any] = {}


def one_run(learner: str, seed: int, model: str, goal: str, out: str, steps: int, eval_every: int,
            eval_episodes: int, starts: int, reward: str = "squared",
            extra: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    import torch

    import teachbot.train as train_mod
    from teachbot.pipelines.perception_run import column, train_one

    torch.set_num_threads(1)
    c0, t0 = time.process_time(), time.perf_counter()
    env_kwargs = {"model": model, "goal_image": goal, "start_mode": "random", "reward": reward}
    # per-episode evaluation figures (round 4): the trainer's evaluate() is wrapped for this run
    # only (eval.csv keeps means); each evaluation's final true distances, latent returns, successes
    per_episode: list[dict[str, Any]] = []
    evaluate = train_mod.evaluate

    def recording_evaluate(*a: Any, **k: Any) -> dict[str, Any]:
        res = evaluate(*a, **k)
        per_episode.append({
            "final_distance_m": [float(v) for v in res.get("final_distances", [])],
            "latent_return": [float(v) for v in res["returns"]],
            "success": [float(v) for v in res["successes"]],
        })  # fmt: skip
        return res

    train_mod.evaluate = recording_evaluate  # type: ignore[assignment]
    try:
        r = train_one(
            learner,
            Path(out) / f"{learner}_s{seed}",
            seed,
            env_kwargs,
            steps,
            eval_every,
            eval_episodes,
            starts,
            extra or None,
        )
    finally:
        train_mod.evaluate = evaluate  # type: ignore[assignment]
    if extra:
        r["env"].close()
        r["eval_env"].close()
    eps, evs = r["episodes"], r["evals"]
    res = {
        "learner": learner,
        "seed": seed,
        "steps": steps,
        "episode_step": column(eps, "step"),
        "episode_return": column(eps, "return"),
        "eval_step": column(evs, "step"),
        "eval_final_distance_m": column(evs, "final_distance_mean"),
        "eval_success_rate": column(evs, "success_rate"),
        "final_success_rate": column(evs, "success_rate")[-1],
        "final_distance_m": column(evs, "final_distance_mean")[-1],
        "eval_latent_return": column(evs, "return_mean"),
        "eval_per_episode": per_episode,
        "reward": reward,
        "overrides": dict(extra or {}),
        "cpu_seconds": time.process_time() - c0,
        "wall_seconds": time.perf_counter() - t0,
        "loadavg": list(os.getloadavg()),
    }
    atomic_write_json(Path(out) / f"{learner}_s{seed}.json", res)
    return res


def _selected(r: dict[str, Any]) -> float:
    """True success at the evaluation whose noise-free *latent* return was highest."""
    ret = np.asarray(r["eval_latent_return"], float)
    return float(np.asarray(r["eval_success_rate"], float)[int(np.nanargmax(ret))])


def _stats(v: np.ndarray) -> dict[str, Any]:
    return {
        "median": float(np.median(v)) if len(v) else float("nan"),
        "interval_min_max": [float(v.min()), float(v.max())] if len(v) else None,
        "interval_coverage": 1 - 2 * 0.5 ** len(v) if len(v) else None,
    }


def summarize(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Per learner: the primary metric (success of the evaluation chosen by latent return, second
    pre-registration) and the last evaluation's success (the first's), medians + [min, max]."""
    from scipy.stats import mannwhitneyu

    out: dict[str, Any] = {}
    for learner, rs in runs.items():
        s = np.array([r["final_success_rate"] for r in rs])
        d = np.array([r["final_distance_m"] for r in rs])
        # the evaluation with the highest *latent* return (no true-state information); runs of the
        # first pre-registration lack the latent column and fall back to their last evaluation
        sel = np.array([_selected(r) if r.get("eval_latent_return") else r["final_success_rate"] for r in rs])
        st, ss = _stats(s), _stats(sel)
        out[learner] = {
            "seeds": [r["seed"] for r in rs],
            "selected_by_latent_return_success": sel.tolist(),
            "selected_median_success": ss["median"],
            "selected_median_success_interval_min_max": ss["interval_min_max"],
            "final_success_rate": s.tolist(),
            "final_distance_m": d.tolist(),
            "median_success": st["median"],
            "median_success_interval_min_max": st["interval_min_max"],
            "interval_coverage": st["interval_coverage"],
            "median_distance_m": float(np.median(d)) if len(d) else float("nan"),
            "cpu_seconds_mean": float(np.mean([r["cpu_seconds"] for r in rs])) if rs else float("nan"),
            "target_primary_selected_median>=0.8": bool(len(sel) == len(SEEDS) and np.median(sel) >= 0.8),
            "last_eval_median>=0.8": bool(len(s) == len(SEEDS) and np.median(s) >= 0.8),
        }
    a, b = runs.get("ddpg", []), runs.get("pets", [])
    if len(a) >= 2 and len(b) >= 2:
        for key, name in (("selected_by_latent_return_success", "selected"), ("final_success_rate", "last")):
            sa, sb = out["ddpg"][key], out["pets"][key]
            if np.ptp(sa + sb) > 0:
                p = float(mannwhitneyu(sa, sb, alternative="two-sided").pvalue)
                out[f"ddpg_vs_pets_mannwhitney_p_{name}"] = p
    return out


def figure(runs: dict[str, list[dict[str, Any]]], path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    colours = {"ddpg": "tab:blue", "pets": "tab:orange", "pets-head": "tab:green"}
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    for learner, rs in runs.items():
        c = colours.get(learner, "tab:gray")
        for i, r in enumerate(rs):
            lab = learner if i == 0 else None
            x, y = np.asarray(r["episode_step"]), np.asarray(r["episode_return"])
            k = min(5, len(y))
            if k:
                ax[0].plot(x[k - 1 :], np.convolve(y, np.ones(k) / k, "valid"), color=c, alpha=0.6, label=lab)
            ax[1].plot(
                r["eval_step"],
                np.asarray(r["eval_final_distance_m"]) * 100,
                "o-",
                color=c,
                alpha=0.6,
                label=lab,
            )
            ax[2].plot(r["eval_step"], r["eval_success_rate"], "s-", color=c, alpha=0.6, label=lab)
    ax[0].set(
        xlabel="env steps", ylabel="episode return (mean of 5)", title="latent reward (Fig. 11), per seed"
    )
    ax[1].axhline(4, ls="--", color="0.5", lw=0.8, label="4 cm")
    ax[1].set(xlabel="env steps", ylabel="true final error [cm]", title="true error (evaluation)")
    ax[2].axhline(0.8, ls="--", color="0.5", lw=0.8, label="target 0.8")
    ax[2].set(xlabel="env steps", ylabel="eval episodes within 4 cm", ylim=(-0.05, 1.05), title="success")
    for a in ax:
        a.legend(fontsize=7)
    savefig(fig, path)


def perception_model(out: Path) -> tuple[str, str]:
    """Train teach's default perception on the default demo set (made if missing); (model, goal)."""
    from teachbot.perception.demos import make_demos
    from teachbot.perception.pipeline import train_from_videos
    from teachbot.perception.tcn import TCNConfig
    from teachbot.pipelines.teach import default_embedding

    demos = out / "demos"
    if not (demos / "demos.json").is_file():
        make_demos(demos, n=15, frames=100, size=64, seed=0, progress=False)
    model = out / "perception" / "model.pt"
    if not model.is_file():
        train_from_videos(demos, out / "perception", default_embedding(), TCNConfig(seed=0), holdout=5,
                          model_path=model, progress=False)  # fmt: skip
    return str(model), str(demos / "goal.png")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", help="perception model (default: train teach's default on the default demos)")
    p.add_argument("--goal-image")
    p.add_argument("--learners", default="ddpg,pets")
    p.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", default="runs/bench_perception_arm")
    p.add_argument("--smoke", action="store_true")
    p.add_argument(
        "--reward",
        choices=("squared", "distance"),
        default=REWARD,
        help="latent reward: squared -||.||^2 (Teaching Real Robots) or distance -||.|| (pre-registered default)",
    )
    p.add_argument(
        "--ddpg-set", action="append", default=[], metavar="KEY=VALUE", help="DDPG/trainer override"
    )
    p.add_argument(
        "--pets-set", action="append", default=[], metavar="KEY=VALUE", help="PETS/trainer override"
    )
    p.add_argument(
        "--pets-head-set", action="append", default=[], metavar="KEY=VALUE", help="pets-head/trainer override"
    )
    p.add_argument("--tag", default="", help="results go to benchmarks/results/perception_arm[_TAG].json")
    p.add_argument(
        "--summarize-only",
        action="store_true",
        help="run nothing: summarize finished seeds, report unfinished ones",
    )
    args = p.parse_args(argv)
    sets: dict[str, dict[str, Any]] = {"ddpg": {**DDPG_EXTRA}, "pets": {**PETS_EXTRA}, "pets-head": {}}
    for lr, kvs in (("ddpg", args.ddpg_set), ("pets", args.pets_set), ("pets-head", args.pets_head_set)):
        for kv in kvs:
            k, sep, v = kv.partition("=")
            if not sep:
                p.error(f"--{lr}-set {kv!r}: expected KEY=VALUE")
            sets[lr][k] = v
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load0 = list(os.getloadavg())
    seeds = [int(s) for s in args.seeds.split(",")]
    learners = args.learners.split(",")
    steps, every, n_eval, starts = dict(STEPS), dict(EVAL_EVERY), 10, 250
    if args.smoke:
        from teachbot.perception.demos import make_demos
        from teachbot.perception.model import EmbeddingConfig, build_model, save_model

        make_demos(out / "demos", n=1, frames=5, size=32, progress=False)
        save_model(out / "m.pt", build_model(EmbeddingConfig(image_size=32)))
        args.model, args.goal_image, seeds = str(out / "m.pt"), str(out / "demos" / "goal.png"), [0]
        steps, every, n_eval, starts = {k: 60 for k in steps}, {k: 60 for k in every}, 1, 30
    if not args.model:
        args.model, args.goal_image = perception_model(out)
    goal = args.goal_image or str(Path(args.model).parent / "goal.png")
    # interleaved (ddpg 0, pets 0, ddpg 1, ...): a run cut short still has both learners' first seeds
    jobs = [
        (lr, s) for s in seeds for lr in learners if args.smoke or not (out / f"{lr}_s{s}.json").is_file()
    ]
    if args.summarize_only:
        jobs = []

    def report(r: dict[str, Any]) -> None:
        print(
            r["learner"],
            r["seed"],
            "success",
            r["final_success_rate"],
            "dist",
            r["final_distance_m"],
            flush=True,
        )

    if args.workers <= 1:  # in this process (the smoke run: no pool)
        for lr, s in jobs:
            report(one_run(lr, s, args.model, goal, str(out), steps[lr], every[lr], n_eval, starts, args.reward,
                           sets.get(lr)))  # fmt: skip
    else:
        # spawn, not fork: a worker forked after this process rendered (osmesa) or ran torch can hang
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx) as ex:
            futs = [ex.submit(one_run, lr, s, args.model, goal, str(out), steps[lr], every[lr], n_eval, starts,
                              args.reward, sets.get(lr)) for lr, s in jobs]  # fmt: skip
            for f in futs:
                report(f.result())
    runs = {
        lr: [
            json.loads((out / f"{lr}_s{s}.json").read_text())
            for s in seeds
            if (out / f"{lr}_s{s}.json").is_file()
        ]
        for lr in learners
    }
    unfinished = {}  # runs cut short (time): their evaluations so far, from the run's eval.csv
    for lr in learners:
        for s in seeds:
            f = out / f"{lr}_s{s}" / "eval.csv"
            if not (out / f"{lr}_s{s}.json").is_file() and f.is_file():
                import csv

                rows = list(csv.DictReader(f.open()))
                unfinished[f"{lr}_s{s}"] = [
                    {k: r.get(k) for k in ("step", "success_rate", "final_distance_mean")} for r in rows
                ]
    res = {
        "unfinished": unfinished,
        "preregistered": "see the module docstring (seeds 0-4, 10 eval episodes, median + [min, max], Mann-Whitney)",
        "model": args.model,
        "goal_image": goal,
        "steps": steps,
        "reward": args.reward,
        "overrides": sets,
        "summary": summarize(runs),
        "runs": runs,
        "loadavg_start": load0,
        "loadavg_end": list(os.getloadavg()),
    }
    figure(runs, out / "fig11.png")
    name = (
        "perception_arm_smoke.json"
        if args.smoke
        else f"perception_arm{'_' + args.tag if args.tag else ''}.json"
    )
    # a smoke run goes beside its run directory, never over the committed results
    atomic_write_json((out if args.smoke else Path(__file__).parent / "results") / name, res)
    print(json.dumps(res["summary"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
