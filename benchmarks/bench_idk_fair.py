"""A fair, pre-registered comparison of exploration rules on the grid grasper (Robotic Grasper using Raspberry Pi).

    python benchmarks/bench_idk_fair.py [--scenario undecidable|grid20] [--workers N]
        -> benchmarks/results/idk_fair/<scenario>.json
    python benchmarks/bench_idk_fair.py --time-one     # one full-size run per method: CPU seconds
    python benchmarks/bench_idk_fair.py --smoke        # checks that the script runs (3 epochs: figures mean nothing)

Every method gets its free parameter chosen the same way, then all are compared on fresh seeds.
Everything below is fixed before the first full run; a later look at more seeds is reported as such.

**Scenarios.** ``undecidable`` (primary): grasp-grid-undecidable, grid 10, 100 epochs, step limit
100 (the setting of the paper's Fig. 3e, "successful 91 % of the time"). ``grid20`` (secondary):
grasp-grid 20 x 20, 500 epochs, step limit 200. An epoch is one attempt from an edge start; every
method of a seed sees the same starts and, where the network has the same shape, the same initial
trunk weights. All settings not named are the ``idk-dqn`` agent's defaults (lr 0.3, batch 30,
replay 1,000, gamma 0.95, target clipping).

**Metric.** ``success_rate``: the fraction of all epochs of a run that end at the goal (the
paper's measure: online learning, no window).

**Methods and candidates** (4 candidate configurations each, :data:`CANDIDATES`):

* ``egreedy-const``: constant epsilon in {0.05, 0.1, 0.2, 0.4};
* ``egreedy-decay``: (eps_start, eps_decay every 10 epochs) in {(1, 0.05), (0.5, 0.01), (1, 0.1), (0.5, 0.05)};
* ``softmax``: Boltzmann temperature in {0.03, 0.1, 0.3, 1};
* ``idk-paper``: the paper's rule (IDK only as the strict argmax), revelation factor in {0.5, 0.7, 0.9, 1};
* ``idk-margin``: IDK also within a margin of the best action, margin in {0.2, 0.5, 1, 2};
* ``idk-heads``: IDK where 5 bootstrapped heads disagree, idk_agree in {0.4, 0.6, 0.8, 1};
* ``true-state`` (the simulation's upper reference for a learner): ``egreedy-decay``'s network and
  candidates, fed the true state instead of the image (one-hots of the row and the column, the
  margin included, and of the zoom), so nothing is hidden from it, not even where the object is
  when the image is black.

Also reported, without tuning: ``planner``, the scripted policy given the true state (move to the
nearest centre cell, zoom in, grasp), the best any policy can do within the step limit.

**Tuning.** Seeds 1000-1004 (5 tuning seeds): every candidate of every method; the candidate with
the highest mean ``success_rate`` over those 5 seeds is selected (a tie: the first listed).

**Confirmation.** Seeds 2000-2019 (20 fresh seeds, never used in tuning or development): every
method at its selected candidate. Tests, all on the per-seed paired differences, two-sided
Wilcoxon signed-rank (``scipy.stats.wilcoxon``): ``idk-heads`` against each of the 5 other learning
methods (a family of 5, Holm-corrected at alpha = 0.05); reported beside them, untested:
``idk-heads`` against ``true-state``. The claim "the uncertainty-triggered IDK is at least as good as
the best tuned baseline" holds if its mean is above every other learning method's and the Holm-
adjusted p of each of the 5 is below 0.05; a miss is reported as one. Means carry 95 % percentile
bootstrap intervals over the seeds.

**Sensitivity** (declared here, run after the confirmation): seeds 3000-3009 (10 more fresh seeds),
each method at its selected candidate, one factor changed at a time: the revelation factor rho in
{0.5, 1.0} (the methods with an IDK output: ``idk-paper``, ``idk-margin``; in the others rho has no
role), gamma in {0.9, 0.97}, and the step limit in {0.5, 2} x the scenario's. The table gives each
cell's mean ``success_rate`` and its change from the selected setting on the same 10 seeds.

**Budget.** ``--time-one`` runs one full-size training run of each method and prints the CPU
seconds and the estimated total of the full script (tuning 140 runs, confirmation 140, sensitivity
390; a planner run costs next to nothing).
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
TUNING_SEEDS = list(range(1000, 1005))
CONFIRMATION_SEEDS = list(range(2000, 2020))
SENSITIVITY_SEEDS = list(range(3000, 3010))
SCENARIOS: dict[str, dict[str, Any]] = {
    "undecidable": {"grid": 10, "undecidable": True, "epochs": 100, "max_steps": 100},
    "grid20": {"grid": 20, "undecidable": False, "epochs": 500, "max_steps": 200},
}
_DECAY = [
    {"eps_start": 1.0, "eps_decay": 0.05},
    {"eps_start": 0.5, "eps_decay": 0.01},
    {"eps_start": 1.0, "eps_decay": 0.1},
    {"eps_start": 0.5, "eps_decay": 0.05},
]
#: method -> (fixed agent fields, the 4 candidate settings of its free parameter(s))
CANDIDATES: dict[str, tuple[dict[str, Any], list[dict[str, Any]]]] = {
    "egreedy-const": (
        {"mode": "egreedy", "eps_decay": 0.0},
        [{"eps_start": e, "eps_min": e} for e in (0.05, 0.1, 0.2, 0.4)],
    ),
    "egreedy-decay": ({"mode": "egreedy"}, _DECAY),
    "softmax": ({"mode": "softmax"}, [{"temperature": t} for t in (0.03, 0.1, 0.3, 1.0)]),
    "idk-paper": ({"mode": "idk", "idk_margin": 0.0}, [{"revelation": r} for r in (0.5, 0.7, 0.9, 1.0)]),
    "idk-margin": ({"mode": "idk"}, [{"idk_margin": m} for m in (0.2, 0.5, 1.0, 2.0)]),
    "idk-heads": ({"mode": "idk", "idk_rule": "heads"}, [{"idk_agree": a} for a in (0.4, 0.6, 0.8, 1.0)]),
    "true-state": ({"mode": "egreedy"}, _DECAY),
}
TESTED = ("egreedy-const", "egreedy-decay", "softmax", "idk-paper", "idk-margin")
HAS_IDK_OUTPUT = ("idk-paper", "idk-margin")
SENSITIVITY: dict[str, list[Any]] = {"revelation": [0.5, 1.0], "gamma": [0.9, 0.97], "step_limit": [0.5, 2.0]}


def one_hot_state(env: Any) -> np.ndarray:
    """The true state as three one-hots side by side: row, column (margin included) and zoom."""
    side = env.hi - env.lo + 1
    x = np.zeros(2 * side + env.zoom_levels, np.float32)
    x[env.row - env.lo] = x[side + env.col - env.lo] = x[2 * side + env.zoom] = 1.0
    return x


def train_run(
    method: str, params: dict[str, Any], sc: dict[str, Any], seed: int, **change: Any
) -> dict[str, Any]:
    """One online training run; ``change``: gamma / revelation / step_limit (a factor of the scenario's)."""
    import gymnasium as gym

    from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
    from teachbot.buffers import Batch
    from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts

    max_steps = int(round(sc["max_steps"] * change.get("step_limit", 1.0)))
    env = GraspGridEnv(sc["grid"], max_steps=max_steps, undecidable=sc["undecidable"])
    fields = {**CANDIDATES[method][0], **params}
    for k in ("gamma", "revelation"):
        if k in change:
            fields[k] = change[k]
    cfg = IdkDQNConfig(**fields)
    true_state = method == "true-state"
    obs_space = (
        gym.spaces.Box(0.0, 1.0, one_hot_state(env).shape, np.float32)
        if true_state
        else env.observation_space
    )
    agent = IdkDQN(obs_space, env.action_space, cfg, seed=seed)
    starts = edge_starts(sc["grid"], sc["epochs"], seed)
    success = np.zeros(len(starts))
    cpu0 = time.process_time()
    for ep, start in enumerate(starts):
        img, info = env.reset(options={"start": start})
        obs = one_hot_state(env) if true_state else img
        done = False
        while not done:
            a = agent.act(obs, explore=True)
            img, r, term, trunc, info = env.step(a)
            nobs = one_hot_state(env) if true_state else img
            agent.update(
                Batch(obs[None], np.asarray([a]), np.asarray([r], np.float32), nobs[None],
                      np.asarray([float(term)], np.float32))
            )  # fmt: skip
            obs, done = nobs, term or trunc
        agent.on_episode_end()
        success[ep] = info["is_success"]
    return {
        "method": method,
        "params": params,
        "seed": seed,
        "change": change,
        "success_rate": float(success.mean()),
        "cpu_s": time.process_time() - cpu0,
    }


def planner_success(sc: dict[str, Any], seeds: list[int]) -> float:
    """The scripted policy with the true state: nearest centre cell, zoom in, grasp."""
    from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts

    env = GraspGridEnv(sc["grid"], max_steps=sc["max_steps"], undecidable=sc["undecidable"])
    wins = []
    for seed in seeds:
        for start in edge_starts(sc["grid"], sc["epochs"], seed):
            env.reset(options={"start": start})
            while True:
                r, c = min(env.centre, key=lambda rc: abs(env.row - rc[0]) + abs(env.col - rc[1]))
                if env.col != c:  # 0/1: the object's image one column right/left
                    a = 0 if env.col < c else 1
                elif env.row != r:  # 2/3: one row down/up
                    a = 2 if env.row < r else 3
                elif env.zoom < env.zoom_levels - 1:
                    a = 4
                else:
                    a = 6
                _, _, term, trunc, info = env.step(a)
                if term or trunc:
                    break
            wins.append(info["is_success"])
    return float(np.mean(wins))


def run_all(jobs: list[tuple], workers: int, phase: str = "runs") -> list[dict[str, Any]]:
    """Every job's train_run result, in the jobs' order; a progress bar (stderr) counts finished runs."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    with tqdm(total=len(jobs), desc=phase, unit="run", file=sys.stderr) as bar:
        if workers <= 1:
            out = []
            for m, p, sc, s, ch in jobs:
                out.append(train_run(m, p, sc, s, **ch))
                bar.update()
            return out
        with ProcessPoolExecutor(workers) as ex:
            futs = [ex.submit(train_run, m, p, sc, s, **ch) for m, p, sc, s, ch in jobs]
            for _ in as_completed(futs):
                bar.update()
            return [f.result() for f in futs]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="undecidable")
    ap.add_argument("--workers", type=int, default=1, help="processes (1: in this one)")
    ap.add_argument("--out", default=None, help="JSON (default: benchmarks/results/idk_fair/<scenario>.json)")
    ap.add_argument(
        "--smoke", action="store_true", help="1 tuning seed, 2 candidates, 2 seeds, 3 epochs of 20 steps"
    )
    ap.add_argument("--time-one", action="store_true", help="one full-size run per method: CPU seconds")
    a = ap.parse_args(argv)
    sc_name = f"{a.scenario}_smoke" if a.smoke else a.scenario
    sc = {**SCENARIOS[a.scenario], "epochs": 3, "max_steps": 20} if a.smoke else SCENARIOS[a.scenario]
    tuning, confirm, sens = (
        ([1000], [2000, 2001], [3000]) if a.smoke else (TUNING_SEEDS, CONFIRMATION_SEEDS, SENSITIVITY_SEEDS)
    )
    out = Path(
        a.out
        or ROOT
        / (
            f"runs/bench_idk_fair_{sc_name}.json"
            if a.smoke or a.time_one
            else f"benchmarks/results/idk_fair/{sc_name}.json"
        )
    )
    res: dict[str, Any] = {"scenario": sc_name, "settings": sc, "smoke": a.smoke}
    if a.time_one:
        runs = [train_run(m, CANDIDATES[m][1][0], sc, TUNING_SEEDS[0]) for m in CANDIDATES]
        per = {r["method"]: round(r["cpu_s"], 2) for r in runs}
        # runs per method: 4 candidates x tuning seeds, the confirmation seeds, and the sensitivity
        # seeds at the selected setting and at 4 changes (+2 revelation values with an IDK output)
        n_m = {
            m: 4 * len(TUNING_SEEDS)
            + len(CONFIRMATION_SEEDS)
            + len(SENSITIVITY_SEEDS) * (5 + 2 * (m in HAS_IDK_OUTPUT))
            for m in CANDIDATES
        }
        total = sum(per[m] * n_m[m] for m in CANDIDATES)
        res.update(
            cpu_s_one_run=per, runs=n_m, est_total_cpu_s=round(total), est_total_cpu_h=round(total / 3600, 2)
        )
        res["planner_success_tuning_seeds"] = planner_success(sc, TUNING_SEEDS)
        print(json.dumps(res, indent=2))
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=2) + "\n")
        return 0
    t0 = time.time()
    n_cand = 2 if a.smoke else 4
    # 1. tuning: every candidate of every method on the tuning seeds; the best mean is selected
    jobs = [(m, p, sc, s, {}) for m, (_, cands) in CANDIDATES.items() for p in cands[:n_cand] for s in tuning]
    tune = run_all(jobs, a.workers, "tuning")
    selected: dict[str, dict[str, Any]] = {}
    res["tuning"] = {}
    for m, (_, cands) in CANDIDATES.items():
        means = [float(np.mean([r["success_rate"] for r in tune if r["method"] == m and r["params"] == p]))
                 for p in cands[:n_cand]]  # fmt: skip
        selected[m] = cands[:n_cand][int(np.argmax(means))]  # argmax: the first of equal means
        res["tuning"][m] = {"candidates": cands[:n_cand], "means": means, "selected": selected[m]}
    # 2. confirmation on fresh seeds
    conf = run_all(
        [(m, selected[m], sc, s, {}) for m in CANDIDATES for s in confirm], a.workers, "confirmation"
    )
    vals = {m: np.array([r["success_rate"] for r in conf if r["method"] == m]) for m in CANDIDATES}
    from teachbot.stats import holm, interval, paired_test

    res["confirmation"] = {
        m: {
            "mean": float(v.mean()),
            "ci": [float(interval(v).low), float(interval(v).high)],
            "per_seed": v.tolist(),
        }
        for m, v in vals.items()
    }
    res["planner"] = planner_success(sc, confirm)
    tests = {m: paired_test(vals["idk-heads"], vals[m]) for m in TESTED}
    for m, p_adj in zip(TESTED, holm([tests[m]["p"] for m in TESTED])):
        tests[m]["p_holm"] = p_adj
    res["tests_idk_heads_vs"] = tests
    res["idk_heads_vs_true_state"] = paired_test(vals["idk-heads"], vals["true-state"])
    res["claim_holds"] = all(
        vals["idk-heads"].mean() > vals[m].mean() and tests[m]["p_holm"] < 0.05 for m in TESTED
    )
    # 3. sensitivity: one factor at a time, at the selected settings, on more fresh seeds
    changes: list[dict[str, Any]] = [{}]
    changes += [{"gamma": g} for g in SENSITIVITY["gamma"]] + [
        {"step_limit": f} for f in SENSITIVITY["step_limit"]
    ]
    sjobs = [(m, selected[m], sc, s, ch) for m in CANDIDATES for ch in changes for s in sens]
    sjobs += [(m, selected[m], sc, s, {"revelation": rho}) for m in HAS_IDK_OUTPUT
              for rho in SENSITIVITY["revelation"] for s in sens]  # fmt: skip
    srun = run_all(sjobs, a.workers, "sensitivity")
    table: dict[str, dict[str, Any]] = {}
    for m in CANDIDATES:
        base = np.array([r["success_rate"] for r in srun if r["method"] == m and not r["change"]])
        row: dict[str, Any] = {"selected": float(base.mean())}
        for ch in changes[1:] + [{"revelation": rho} for rho in SENSITIVITY["revelation"]]:
            v = np.array([r["success_rate"] for r in srun if r["method"] == m and r["change"] == ch])
            key = ",".join(f"{k}={x}" for k, x in ch.items())
            row[key] = None if v.size == 0 else {"mean": float(v.mean()), "change": float((v - base).mean())}
        table[m] = row
    res["sensitivity"] = table
    res["cpu_s"] = round(sum(r["cpu_s"] for r in tune + conf + srun), 1)
    res["wall_s"] = round(time.time() - t0, 1)
    res["seeds"] = {"tuning": tuning, "confirmation": confirm, "sensitivity": sens}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    for m in CANDIDATES:
        c = res["confirmation"][m]
        t = tests.get(m)
        extra = f"  idk-heads - it: {t['mean_diff']:+.3f}, Holm p {t['p_holm']:.3g}" if t else ""
        print(f"{m:14s} {selected[m]}  success {c['mean']:.3f} [{c['ci'][0]:.3f}, {c['ci'][1]:.3f}]{extra}")
    print(f"planner (true state) {res['planner']:.3f}; claim holds: {res['claim_holds']}; wrote {out}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
