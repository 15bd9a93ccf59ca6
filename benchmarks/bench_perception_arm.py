"""Benchmark (issue 5, seed 000 Fig. 11): the arm trained from images — PETS vs DDPG+HER on
``arm-reach-image`` with a trained embedding and a goal image. Records the latent reward of every
training episode (the reward over training time) and the true tool-to-goal error of noise-free
evaluations, per agent, and draws them.

    python benchmarks/bench_perception_arm.py --model runs/perception/model.pt \
        --goal-image runs/demos/goal.png --steps 1500
    python benchmarks/bench_perception_arm.py --smoke     # untrained model, 60 steps

Writes benchmarks/results/perception_arm_<agents>.json (or perception_arm_smoke.json) and
<out>/fig11_<agents>.png; ``--plot A.json B.json`` redraws one figure from several result files. The load average is recorded: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from teachbot.experiments.perception_arm import PETS_CPU, _col, train_one
from teachbot.io import atomic_write_json


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--model")
    p.add_argument("--goal-image")
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--agents", default="pets,ddpg")
    p.add_argument("--out", default="runs/bench_perception_arm")
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--plot", nargs="+", help="only draw <out>/fig11.png from these result JSON files")
    args = p.parse_args(argv)
    if args.plot:
        import json

        merged: dict = {"agents": {}}
        for f in args.plot:
            merged["agents"].update(json.loads(Path(f).read_text())["agents"])
        Path(args.out).mkdir(parents=True, exist_ok=True)
        figure(merged, Path(args.out) / "fig11.png")
        return 0
    out = Path(args.out)
    if args.smoke:
        from teachbot.perception.demos import make_demos
        from teachbot.perception.model import EmbeddingConfig, build_model, save_model

        make_demos(out / "demos", n=1, frames=5, size=32, progress=False)
        save_model(out / "m.pt", build_model(EmbeddingConfig(image_size=32)))
        args.model, args.goal_image, args.steps = str(out / "m.pt"), str(out / "demos" / "goal.png"), 60
    if not args.model or not args.goal_image:
        p.error("--model and --goal-image are needed (or --smoke)")
    env_kwargs = {"model": args.model, "goal_image": args.goal_image, "start_mode": "random"}
    eval_every = max(args.steps // 6, 50)
    res: dict = {
        "steps": args.steps,
        "seed": args.seed,
        "model": args.model,
        "goal_image": args.goal_image,
        "pets_settings": PETS_CPU,
        "loadavg_start": list(os.getloadavg()),
        "agents": {},
    }
    for agent in args.agents.split(","):
        t0 = time.perf_counter()
        r = train_one(
            agent,
            out / agent,
            args.seed,
            env_kwargs,
            args.steps,
            eval_every,
            5 if not args.smoke else 1,
            250 if not args.smoke else 50,
        )
        eps, evs = r["episodes"], r["evals"]
        res["agents"][agent] = {
            "wall_seconds": time.perf_counter() - t0,
            "episode_step": _col(eps, "step"),
            "episode_return": _col(eps, "return"),
            "eval_step": _col(evs, "step"),
            "eval_return": _col(evs, "return_mean"),
            "eval_final_distance_m": _col(evs, "final_distance_mean"),
            "eval_success_rate": _col(evs, "success_rate"),
            "final_distance_m": _col(evs, "final_distance_mean")[-1],
            "best_eval_distance_m": float(np.nanmin(_col(evs, "final_distance_mean"))),
        }
        print(agent, {k: v for k, v in res["agents"][agent].items() if not isinstance(v, list)}, flush=True)
    res["loadavg_end"] = list(os.getloadavg())
    tag = "_".join(args.agents.split(","))
    figure(res, out / f"fig11_{tag}.png")
    name = "perception_arm_smoke.json" if args.smoke else f"perception_arm_{tag}.json"
    # a smoke run goes beside its run directory, never over the committed results
    atomic_write_json((out if args.smoke else Path(__file__).parent / "results") / name, res)
    return 0


def figure(res: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for agent, a in res["agents"].items():
        x, y = np.asarray(a["episode_step"]), np.asarray(a["episode_return"])
        line = ax[0].plot(x, y, alpha=0.3)[0]
        k = min(5, len(y))
        ax[0].plot(
            x[k - 1 :],
            np.convolve(y, np.ones(k) / k, "valid"),
            color=line.get_color(),
            label=f"{agent} (mean of {k})",
        )
        ax[1].plot(a["eval_step"], np.asarray(a["eval_final_distance_m"]) * 100, "o-", label=agent)
    ax[0].set(
        xlabel="env steps",
        ylabel="episode return (sum of -||y - y_goal||^2)",
        title="reward over training time",
    )
    ax[1].axhline(4, ls="--", color="0.5", lw=0.8, label="4 cm")
    ax[1].set(
        xlabel="env steps", ylabel="final tool-goal error [cm]", title="true error (evaluation, no noise)"
    )
    for a in ax:
        a.legend(fontsize=7)
    savefig(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
