"""Calibrate the obstacle test of Lifelong Learning Perspective (Fig. 7) before any EBNN run on it.

    python benchmarks/calib_ebnn_obstacles.py [--stage 1|2] [--workers N]
        -> benchmarks/results/ebnn_calibration/stage<N>.json, stage<N>.png
    python benchmarks/calib_ebnn_obstacles.py --smoke    # 2 seeds, 4 episodes: the script runs

The paper's premise: trained without obstacles, plain Q-learning "consistently failed" when large
obstacles blocked the path, while EBNN "reliably (>90%)" reached the marker. A test of that claim
needs a world where the first half holds: plain Q fails while the task itself stays doable. This
script measures only plain Q-learning and two scripted references (no EBNN run) on a declared list
of candidate obstacle tests, and picks one by a rule fixed here before the run.

**Registered before the first run (both stages).**

* Calibration seeds 700-719 (20 seeds; the EBNN tuning seeds 900-904 and every confirmation seed
  are other numbers).
* Plain Q-learning (``qlambda``, its defaults) trained on the static task (room A, the marker at
  place 0, no obstacles, ε-greedy as in the experiments) for **20 episodes** (the paper's data scale:
  "on average, less than 20 training examples per Q-network") and, descriptive only, 40 episodes
  (the earlier experiments' length).
* Each controller is tested greedily on the experiments' 50 test starts of its seed
  (``episode_seed(seed, i, stream=3)``) with one obstacle of each candidate, and with none.
* References, on the same 20 x 50 = 1,000 starts: ``bearing`` (steers by the true bearing to the
  marker, ``analysis.steer_policy``: it shows what the world and its avoidance routine allow) and
  ``camera`` (steers by the bearing the camera values code, straight on while they are blank:
  ``analysis.camera_steer_policy``; what a reactive controller can do from the percept alone).
* **Rule**: the frozen test is the first candidate in the stage's order where plain Q's mean greedy
  success after 20 episodes is <= 0.30 and the bearing reference's success is >= 0.90. If none
  qualifies, the script says so and nothing is frozen.

**Stage 1** (obstacle side in m; ``occluding``: the box hides the marker from the camera while it
is on the line of sight; the episode ends as lost only when the marker leaves the pan range; boxes
0.1 m from walls and furniture, as the world had then): 1. 0.8-1.1, seen over (the earlier test);
2. 1.0-1.3, seen over; 3. 0.8-1.1, occluding; 4. 1.0-1.3, occluding; 5. two boxes of 0.8-1.1,
occluding. (Larger boxes were left out after a look at the bearing reference alone, which needs no
learning: 1.2-1.5 m got 0.8975 and 1.6-2.0 m 0.79 of 400 starts.) Result: none qualified: plain Q
0.62 / 0.60 / 0.44 / 0.38 / 0.41, bearing reference 0.911 / 0.897 / 0.911 / 0.897 / 0.876.

**Why stage 2.** The reference's losses were a fault of the world, not of the task: a box 0.1 m
from a wall sealed the corridor along it, the avoidance routine deflected into that pocket and
turned the robot up to 120 deg in one action, and the marker left the pan range. The world now
keeps every obstacle ``obstacle_passage`` = 0.9 m (more than the robot's 0.6 m width) from walls
and furniture (the reference, alone: 0.98 / 0.96 / 0.98 / 0.91 at 0.8-1.1 / 1.0-1.3 / 1.2-1.5 /
1.4-1.8 m occluding, 500 other starts).

**Stage 2** (0.9 m passage), in this order: 1. 0.8-1.1, seen over; 2. 0.8-1.1, occluding;
3. 1.0-1.3, occluding; 4. 1.2-1.5, occluding; 5. 1.4-1.8, occluding. The plain-Q controllers are
the same as stage 1's (their training has no obstacles and the same seeds); only the tests change.

Result of stage 2: none qualified either. Plain Q after 20 episodes 0.675 / 0.473 / 0.420 / 0.407 /
0.359, bearing reference 0.974 / 0.974 / 0.969 / 0.969 / 0.938 (camera reference 0.974 / 0.937 /
0.892 / 0.830 / 0.704). Plain Q does not "consistently fail" here: it degrades with larger and
occluding boxes, while the reference falls below 0.90 beyond 1.4-1.8 m (1.6-2.0 m: 0.888; two
boxes of 1.0-1.3 m: 0.874, 500 other starts).

**Frozen for H1** (decided after stage 2, before any EBNN run on it): the candidate of stage 2
with the lowest plain-Q success among those whose bearing reference is >= 0.90: one occluding box
of 1.4-1.8 m (plain Q 0.359, reference 0.938). The paper's premise (plain Q <= 0.30) is therefore
only partly met, and the H1 verdict says so.

The frozen test then goes into the experiments' code (``ebnn.CALIBRATED_OBSTACLES``) in a commit of
its own, with this file's figures, before the first EBNN run on it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results" / "ebnn_calibration"
SEEDS = list(range(700, 720))
EPISODES = (20, 40)
PRIMARY_EPISODES = 20
N_TEST = 50


def candidate(size: tuple[float, float], occluding: bool, boxes: int = 1) -> dict[str, Any]:
    """One candidate test: ``boxes`` square obstacles of side ``size`` (m), hiding the marker or not."""
    name = f"{'' if boxes == 1 else f'{boxes} x '}{size[0]}-{size[1]} m, {'occluding' if occluding else 'seen over'}"
    return {"name": name, "obstacles": boxes, "obstacle_size": size, "occlusion": occluding}


STAGES: dict[int, list[dict[str, Any]]] = {
    1: [
        candidate((0.8, 1.1), False),
        candidate((1.0, 1.3), False),
        candidate((0.8, 1.1), True),
        candidate((1.0, 1.3), True),
        candidate((0.8, 1.1), True, boxes=2),
    ],
    2: [
        candidate((0.8, 1.1), False),
        *(candidate(size, True) for size in ((0.8, 1.1), (1.0, 1.3), (1.2, 1.5), (1.4, 1.8))),
    ],
}
#: the obstacles' distance from walls and furniture in each stage (stage 1: the world as it was)
PASSAGE = {1: 0.1, 2: 0.9}
PLAIN_Q_MAX, REFERENCE_MIN = 0.30, 0.90


def _env(c: dict[str, Any] | None, stage: int) -> dict[str, Any]:
    base: dict[str, Any] = {"room": "A", "marker": "fixed"}
    if c is not None:
        base.update({k: c[k] for k in ("obstacles", "obstacle_size", "occlusion")})
        base["obstacle_passage"] = PASSAGE[stage]
    return base


def _test_seeds(seed: int, n: int) -> list[int]:
    from teachbot.rollout import episode_seed

    return [episode_seed(seed, i, stream=3) for i in range(n)]


def train_and_test(job: tuple[int, int, int, int]) -> dict[str, Any]:
    """One plain-Q run: train ``episodes`` on the static task, test on every candidate of ``stage``."""
    seed, episodes, n_test, stage = job
    import torch

    from teachbot.agents.ebnn.agent import QLambdaAgent, QLambdaConfig
    from teachbot.agents.ebnn.analysis import greedy_outcomes, q_policy
    from teachbot.envs.nav.marker import NavMarkerEnv
    from teachbot.envs.nav.world import NavBatch
    from teachbot.experiments.ebnn import learn

    torch.set_num_threads(1)
    cpu0 = time.process_time()
    space = NavMarkerEnv()
    agent = QLambdaAgent(space.observation_space, space.action_space, QLambdaConfig(), seed)
    run = learn(agent, {"room": "A", "marker": "fixed"}, seed, episodes, 5, keep=(), stop=False)
    out: dict[str, Any] = {
        "seed": seed,
        "episodes": episodes,
        "learned_at": run["learned_at"],
        "train_success": float(np.mean(run["success"])),
        "test": {},
    }
    seeds = _test_seeds(seed, n_test)
    for c in [None, *STAGES[stage]]:
        r = greedy_outcomes(q_policy(agent.q_values), NavBatch(n_test, **_env(c, stage)), seeds)
        out["test"]["none" if c is None else c["name"]] = {k: r[k] for k in ("success", "lost", "cut")}
    out["cpu_s"] = time.process_time() - cpu0
    return out


def references(seeds: list[int], n_test: int, stage: int) -> dict[str, dict[str, dict[str, float]]]:
    from teachbot.agents.ebnn.analysis import camera_steer_policy, greedy_outcomes, steer_policy
    from teachbot.envs.nav.world import NavBatch

    starts = [s for seed in seeds for s in _test_seeds(seed, n_test)]
    pols = {"bearing": lambda o, b: steer_policy(b), "camera": camera_steer_policy}
    out: dict[str, dict[str, dict[str, float]]] = {}
    for c in [None, *STAGES[stage]]:
        name = "none" if c is None else c["name"]
        out[name] = {}
        for pname, pol in pols.items():
            r = greedy_outcomes(pol, NavBatch(len(starts), **_env(c, stage)), starts)
            out[name][pname] = {k: r[k] for k in ("success", "lost", "cut")}
    return out


def _ci(x: list[float], rng: np.random.Generator) -> list[float]:
    a = np.asarray(x)
    bs = rng.choice(a, (10_000, len(a))).mean(1)
    return [float(np.percentile(bs, 2.5)), float(np.percentile(bs, 97.5))]


def figure(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["none", *[c["name"] for c in res["registered"]["candidates"]]]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(10, 4.2))
    w = 0.2
    for j, ep in enumerate(res["registered"]["episodes"]):
        s = res["summary"][f"qlambda_{ep}"]
        m = [s[n]["mean"] for n in names]
        lo = [s[n]["mean"] - s[n]["ci95"][0] for n in names]
        hi = [s[n]["ci95"][1] - s[n]["mean"] for n in names]
        ax.bar(x + (j - 1.5) * w, m, w, yerr=[lo, hi], capsize=3, label=f"plain Q, {ep} training episodes")
    for j, ref in enumerate(("bearing", "camera")):
        ax.bar(
            x + (j + 0.5) * w,
            [res["references"][n][ref]["success"] for n in names],
            w,
            label=f"reference: {ref} steering",
            alpha=0.6,
        )
    ax.axhline(PLAIN_Q_MAX, color="k", ls=":", lw=1)
    ax.axhline(REFERENCE_MIN, color="k", ls="--", lw=1)
    ax.set_xticks(x, ["no obstacle", *[n.replace(", ", "\n") for n in names[1:]]], fontsize=8)
    ax.set_ylabel("greedy test success")
    ax.set_ylim(0, 1.05)
    chosen = res["frozen"]["name"] if res["frozen"] else "none qualifies"
    sd = res["registered"]["seeds"]
    ax.set_title(f"Obstacle test calibration (seeds {sd[0]}-{sd[-1]}): frozen = {chosen}", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--smoke", action="store_true", help="2 seeds, 4 episodes, 5 test starts")
    ap.add_argument("--stage", type=int, choices=sorted(STAGES), default=max(STAGES))
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args()
    stage = args.stage
    cands = STAGES[stage]
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: must be >= 1")
    from tqdm import tqdm

    seeds = SEEDS[:2] if args.smoke else SEEDS
    episodes = (4,) if args.smoke else EPISODES
    primary = episodes[0]
    n_test = 5 if args.smoke else N_TEST
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0, cpu0, load0 = time.time(), time.process_time(), os.getloadavg()
    jobs = [(s, ep, n_test, stage) for ep in episodes for s in seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(
            tqdm(pool.map(train_and_test, jobs), total=len(jobs), desc="plain Q", unit="run", file=sys.stderr)
        )
    refs = references(seeds, n_test, stage)
    rng = np.random.default_rng(0)
    summary: dict[str, Any] = {}
    for ep in episodes:
        rs = [r for r in runs if r["episodes"] == ep]
        summary[f"qlambda_{ep}"] = {
            name: {
                "mean": float(np.mean([r["test"][name]["success"] for r in rs])),
                "ci95": _ci([r["test"][name]["success"] for r in rs], rng),
                "lost": float(np.mean([r["test"][name]["lost"] for r in rs])),
                "cut": float(np.mean([r["test"][name]["cut"] for r in rs])),
                "per_seed": [r["test"][name]["success"] for r in rs],
            }
            for name in ["none", *[c["name"] for c in cands]]
        }
        summary[f"qlambda_{ep}"]["learned"] = float(np.mean([r["learned_at"] is not None for r in rs]))
    frozen = None
    for c in cands:
        q = summary[f"qlambda_{primary}"][c["name"]]["mean"]
        ref = refs[c["name"]]["bearing"]["success"]
        c_ok = q <= PLAIN_Q_MAX and ref >= REFERENCE_MIN
        print(
            f"{c['name']:28s} plain Q {q:.3f}  bearing ref {ref:.3f}  camera ref "
            f"{refs[c['name']]['camera']['success']:.3f}  {'QUALIFIES' if c_ok else ''}"
        )
        if c_ok and frozen is None:
            frozen = {**c, "obstacle_size": list(c["obstacle_size"])}
    res = {
        "smoke": args.smoke,
        "registered": {
            "stage": stage,
            "obstacle_passage": PASSAGE[stage],
            "seeds": seeds,
            "episodes": list(episodes),
            "primary_episodes": primary,
            "test_starts_per_seed": n_test,
            "candidates": [{**c, "obstacle_size": list(c["obstacle_size"])} for c in cands],
            "rule": f"first candidate with plain-Q mean success <= {PLAIN_Q_MAX} after {primary} "
            f"episodes and bearing reference >= {REFERENCE_MIN}",
        },
        "summary": summary,
        "references": refs,
        "runs": runs,
        "frozen": frozen,
        "cpu_s": round(time.process_time() - cpu0 + sum(r["cpu_s"] for r in runs), 1),
        "wall_s": round(time.time() - t0, 1),
        "load_before_after": [load0, os.getloadavg()],
    }
    (out / f"stage{stage}.json").write_text(json.dumps(res, indent=1))
    figure(res, out / f"stage{stage}.png")
    print(f"frozen: {frozen['name'] if frozen else 'NONE QUALIFIES'}; wrote {out / f'stage{stage}.json'}")


if __name__ == "__main__":
    main()
