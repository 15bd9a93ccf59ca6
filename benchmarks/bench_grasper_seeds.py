"""The Raspberry-Pi grasper's documented training command, run over many seeds.

    python benchmarks/bench_grasper_seeds.py --seeds 0-9,200-209
        -> benchmarks/results/grasper_seeds/summary.json

For each seed it runs the command of docs/guides/idk.md (``DOC_COMMAND``, the same words, with
``--seed S --out RUN --force``) in a subprocess, then measures the trained policy twice, on 20
evaluation episodes each:

* ``eval``: ``teachbot eval``'s figure (:func:`teachbot.evaluate.evaluate_run`, 20 episodes, its
  default evaluation seed): the agent acting without exploration, as the trainer evaluates it;
* ``exported``: the run exported as the docs say (``python -m teachbot.embedded.export RUN FILE
  float16``) and run by the numpy-only :class:`~teachbot.embedded.qpolicy.QPolicy` (what the Pi
  runs: strict argmax over the 8 outputs, "I don't know" a random other action) on ``grasp-grid``
  from 20 edge starts drawn from the evaluation seed.

``--smoke``: seed 100 at 2,000 steps (the script runs; its figures mean nothing).

Per seed it records both success rates, the training episodes that grasped, and the CPU seconds of
the training subprocess. ``--set KEY=VALUE`` appends options to the command (development only: a
result with extra options is not the documented command's, and the summary says so).

Seeds: development used 100-109 only. The pre-registered check (written here before it was run):
seeds 0-9 and the fresh seeds 200-209 with the documented command and no ``--set``; a seed passes
at >= 0.9 success in ``eval`` and in ``exported``; every seed's numbers are reported, passing or not.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
#: the command of docs/guides/idk.md's "Usage" (tests/idk/test_grasper_seeds.py checks it is there)
DOC_COMMAND = (
    "teachbot train --env grasp-grid --agent idk-dqn --steps 20000 "
    "--set batch_size=30 --set buffer_size=1000 --set update_schedule=step"
)
EVAL_EPISODES = 20
EVAL_SEED = 12345  # teachbot eval's default
PASS = 0.9
PREREGISTERED = list(range(10)) + list(range(200, 210))


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def teachbot_exe() -> list[str]:
    exe = Path(sys.executable).with_name("teachbot")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "teachbot.cli"]


def train(seed: int, out: Path, extra: list[str], steps: int | None = None) -> float:
    """Run the documented command for one seed; returns the subprocess's CPU seconds."""
    args = shlex.split(DOC_COMMAND)[1:] + ["--seed", str(seed), "--out", str(out), "--force"]
    if steps is not None:  # --smoke only: the last --steps wins
        args += ["--steps", str(steps)]
    for kv in extra:
        args += ["--set", kv]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        teachbot_exe() + args, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def exported_success(run: Path, episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED) -> float:
    """The float16 export of ``run`` run by QPolicy on grasp-grid (what the Pi runs)."""
    from teachbot.embedded.export import export_checkpoint
    from teachbot.embedded.qpolicy import QPolicy
    from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts

    path = export_checkpoint(run, run / "idk_policy.npz", "float16")
    policy = QPolicy.load(str(path), seed=seed)
    env = GraspGridEnv(policy.grid)
    wins = 0
    for start in edge_starts(policy.grid, episodes, seed):
        obs, _ = env.reset(seed=seed, options={"start": start})
        while True:
            a, _ = policy.act(obs)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        wins += bool(info["is_success"])
    return wins / episodes


def run_seed(seed: int, root: Path, extra: list[str], steps: int | None = None) -> dict:
    from teachbot.evaluate import evaluate_run

    run = root / f"s{seed}"
    cpu = train(seed, run, extra, steps)
    res = evaluate_run(run, episodes=EVAL_EPISODES, seed=EVAL_SEED, progress=False)
    with open(run / "episodes.csv") as f:
        rows = f.read().splitlines()
    col = rows[0].split(",").index("success")
    succ = [float(r.split(",")[col]) for r in rows[1:]]
    return {
        "seed": seed,
        "eval": float(res["success_rate"]),
        "exported": exported_success(run),
        "train_episodes": len(succ),
        "train_successes": int(sum(succ)),
        "first_success": next((i + 1 for i, s in enumerate(succ) if s), None),
        "cpu_s": round(cpu, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="0-9,200-209", help="e.g. 0-9,200-209 (the pre-registered check)")
    ap.add_argument("--set", action="append", default=[], help="extra --set KEY=VALUE (development)")
    ap.add_argument("--runs", default="", help="where the runs go (default: a folder under /tmp)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/grasper_seeds/summary.json"))
    ap.add_argument("--smoke", action="store_true", help="seed 100 at 2,000 steps: checks the script runs")
    a = ap.parse_args(argv)
    seeds = [100] if a.smoke else parse_seeds(a.seeds)
    steps = 2000 if a.smoke else None
    root = Path(a.runs or f"/tmp/bench_grasper_seeds_{os.getpid()}")
    rows = []
    t0 = time.time()
    for s in seeds:
        r = run_seed(s, root, a.set, steps)
        rows.append(r)
        ok = "pass" if min(r["eval"], r["exported"]) >= PASS else "FAIL"
        print(
            f"seed {s:4d}: eval {r['eval']:.2f}  exported {r['exported']:.2f}  "
            f"train successes {r['train_successes']:3d}/{r['train_episodes']}  "
            f"first {r['first_success']}  cpu {r['cpu_s']:.1f} s  {ok}",
            flush=True,
        )
    n_pass = sum(min(r["eval"], r["exported"]) >= PASS for r in rows)
    summary = {
        "command": DOC_COMMAND
        + "".join(f" --set {kv}" for kv in a.set)
        + (" --steps 2000" if a.smoke else ""),
        "documented_command": not a.set and not a.smoke,
        "preregistered": sorted(seeds) == PREREGISTERED and not a.set and not a.smoke,
        "eval_episodes": EVAL_EPISODES,
        "eval_seed": EVAL_SEED,
        "pass_threshold": PASS,
        "seeds_passing": n_pass,
        "seeds": len(rows),
        "cpu_s_median": float(np.median([r["cpu_s"] for r in rows])),
        "wall_s": round(time.time() - t0, 1),
        "per_seed": rows,
    }
    print(f"{n_pass} of {len(rows)} seeds reach >= {PASS} (eval and exported)")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
