"""Planner latency per action: teachbot ``pets`` vs mbrl-lib 0.2.0, and achieved FLOP/s vs matmul peak.

One run times, alternately and round by round (ABBA order), on the arm's shapes (11-d model
state, 4-d action):

* teachbot's planner (:meth:`PETSAgent.plan`: CEM over particles through the folded ensemble),
* mbrl-lib's ``TrajectoryOptimizerAgent`` + ``CEMOptimizer`` + ``GaussianMLP`` at the same
  settings (in its own venv, via ``benchmarks/mbrl_planner_worker.py``),
* a 2048x2048 float32 torch matmul (the peak the planner's FLOP/s is compared with; MKL's), and
  the same product by oneDNN (``peak_onednn_gflops``: on the AMD EPYC cores measured, MKL runs its
  generic AVX2 code and oneDNN AVX-512, about 2.2x MKL's rate; the planner's CPU forward is oneDNN's,
  ``cpu_matmul="onednn"``, so its fraction of this peak is recorded too),

* the planner's own forward passes alone (issue 17: where the time goes): ``forward`` = the
  folded ensemble's forward (``folded_forward``: oneDNN linear with bias and SiLU fused) on one
  horizon step's batch, ``forward_bmm`` = the bmm forward (``cpu_matmul="mkl"``: bmm, bias, SiLU),
  and ``bmm_only`` = the same batched matmuls with nothing else, the floor no planner built on
  torch's bmm can beat; all as fractions of the same round's (MKL) matmul peak,

at each preset (``pets_reacher``: the PETS paper's reacher settings; ``realtime``: the 10 Hz arm
preset) and each thread count. Ratios (speed-up, fraction of peak) are taken within a round, where
the three were timed back to back, then the median over rounds is reported: the machine is shared,
and load averages are recorded with every measurement.

    python benchmarks/bench_pets_planner.py             # full run -> benchmarks/results/pets_planner.json
    python benchmarks/bench_pets_planner.py --smoke     # seconds; tiny presets; writes to /tmp
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from teachbot.agents.pets.agent import PETSAgent, PETSConfig
from teachbot.agents.pets.presets import PAPER, REALTIME

ROOT = Path(__file__).resolve().parent
# process CPU time on 1 thread (= compute time, robust to the shared machine's load); wall time when
# timing several threads (CPU time would add the threads up)
CLOCK = time.process_time if os.environ.get("PETS_BENCH_CLOCK", "cpu") == "cpu" else time.perf_counter
MBRL_PY = Path(os.environ.get("MBRL_PYTHON", "/tmp/mbrl-venv/bin/python"))

# The planner settings come from the agent's own presets (teachbot.agents.pets.presets), so the
# benchmark measures exactly what `configs/arm-reach-pets*.toml` run; the model settings (PETS:
# ensemble 5 of 4 x 200 swish, TS-inf, alpha 0.9) are stated here because mbrl-lib needs them too.
_MODEL: dict[str, Any] = dict(ensemble=5, hidden=200, layers=4, propagation="ts_inf", alpha=0.9)
_PLANNER_KEYS = ("particles", "horizon", "population", "elites", "iterations")
PRESETS: dict[str, dict[str, Any]] = {
    # PETS (Chua et al. 2018) reacher: 20 particles, CEM 400/40, H 25, 5 iterations
    "pets_reacher": {**_MODEL, **{k: PAPER[k] for k in _PLANNER_KEYS}},
    # the 10 Hz preset (the agent's defaults, configs/arm-reach-pets.toml): one particle per member
    "realtime": {**_MODEL, **{k: REALTIME[k] for k in _PLANNER_KEYS}},
}
SMOKE = {
    "tiny": dict(
        ensemble=5,
        hidden=32,
        layers=2,
        particles=5,
        propagation="ts_inf",
        population=20,
        elites=4,
        horizon=3,
        iterations=2,
        alpha=0.9,
    )
}


def arm_spaces() -> tuple[gym.spaces.Dict, gym.spaces.Box]:
    box = lambda n: gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)  # noqa: E731
    obs = gym.spaces.Dict({"observation": box(8), "achieved_goal": box(3), "desired_goal": box(3)})
    return obs, gym.spaces.Box(-1.0, 1.0, (4,), np.float32)


def teachbot_agent(p: dict[str, Any]) -> PETSAgent:
    cfg = PETSConfig(
        ensemble_size=p["ensemble"],
        num_elites=p["ensemble"],
        hidden=p["hidden"],
        layers=p["layers"],
        particles=p["particles"],
        propagation=p["propagation"],
        population=p["population"],
        elites=p["elites"],
        horizon=p["horizon"],
        iterations=p["iterations"],
        alpha=p["alpha"],
        device=p.get("device", "cpu"),  # the CPU benchmark; bench_gpu.py passes "cuda"
    )
    obs_space, act_space = arm_spaces()
    agent = PETSAgent(obs_space, act_space, cfg, seed=0)
    agent.trained = True  # latency does not depend on the weights: plan with the initial model
    return agent


def arm_obs() -> dict[str, np.ndarray]:
    return {
        "observation": np.zeros(8, np.float32),
        "achieved_goal": np.array([0.28, 0.0, 0.2], np.float32),
        "desired_goal": np.array([0.17, 0.0, 0.17], np.float32),
    }


def time_teachbot(agent: PETSAgent, reps: int) -> list[float]:
    obs, out = arm_obs(), []
    for _ in range(reps):
        t0 = CLOCK()
        agent.act(obs, explore=True)
        out.append(CLOCK() - t0)
    return out


def matmul_peak(threads: int, n: int = 2048, reps: int = 5) -> float:
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(reps):
        t0 = CLOCK()
        a @ b
        best = min(best, CLOCK() - t0)
    return 2 * n**3 / best / 1e9


def onednn_peak(threads: int, n: int = 2048, reps: int = 5) -> float:
    """:func:`matmul_peak` by oneDNN's linear with a packed weight (the planner's kernel); nan
    without oneDNN."""
    from teachbot.agents.pets.ensemble import onednn_available

    if not onednn_available():
        return float("nan")
    torch.set_num_threads(threads)
    a = torch.randn(n, n)
    w = torch.ops.mkldnn._reorder_linear_weight(torch.randn(n, n), n)
    mm = lambda: torch.ops.mkldnn._linear_pointwise(a, w, None, "none", [], "")  # noqa: E731
    mm()
    best = float("inf")
    for _ in range(reps):
        t0 = CLOCK()
        mm()
        best = min(best, CLOCK() - t0)
    return 2 * n**3 / best / 1e9


class MbrlWorker:
    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [str(MBRL_PY), str(ROOT / "mbrl_planner_worker.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def time(self, preset: dict[str, Any], reps: int, threads: int) -> dict[str, Any]:
        assert self.proc.stdin and self.proc.stdout
        self.proc.stdin.write(
            json.dumps({"cmd": "time", "preset": preset, "reps": reps, "threads": threads}) + "\n"
        )
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("mbrl worker died")
        return json.loads(line)

    def close(self) -> None:
        if self.proc.stdin:
            self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.proc.stdin.close()
        self.proc.wait(timeout=30)


def forward_fractions(agent: PETSAgent, peak: float, passes: int) -> dict[str, float]:
    """Fractions of ``peak`` reached by one horizon step's forward (``forward``: the planner's, oneDNN
    on a CPU), by the bmm forward (``forward_bmm``) and by its bmm calls alone (``bmm_only``), on the
    planner's batch: members x candidates x particles per member."""
    from teachbot.agents.pets.ensemble import FORWARD_BLOCK, folded_forward

    f = agent.evaluator(arm_obs()).model
    c = agent.config
    E = f.members
    B = c.population * (c.particles // E)
    x = torch.randn(E, B, f.weights[0].shape[1], generator=torch.Generator().manual_seed(0))
    bufs = [torch.empty(E, min(FORWARD_BLOCK, B), w.shape[-1]) for w in f.weights]

    def bmm_only() -> None:
        for r0 in range(0, B, FORWARD_BLOCK):
            rows = min(FORWARD_BLOCK, B - r0)
            h = x[:, r0 : r0 + rows]
            for w, buf in zip(f.weights, bufs):
                torch.bmm(h, w, out=buf[:, :rows])
                h = buf[:, :rows]

    flops = f.flops_per_input() * E * B * passes
    out = {}
    f_bmm = f._replace(onednn=None)
    for name, fn in (
        ("forward", lambda: folded_forward(f, x)),
        ("forward_bmm", lambda: folded_forward(f_bmm, x)),
        ("bmm_only", bmm_only),
    ):
        fn()
        t0 = CLOCK()
        for _ in range(passes):
            fn()
        out[f"{name}_frac_peak"] = flops / (CLOCK() - t0) / 1e9 / peak
    return out


def flops_per_action(agent: PETSAgent) -> int:
    ev = agent.evaluator(arm_obs())
    c = agent.config
    return ev.flops(c.population, c.horizon) * c.iterations


def run(
    presets: dict[str, dict[str, Any]], threads_list: list[int], rounds: int, reps: int, use_mbrl: bool
) -> dict[str, Any]:
    worker = MbrlWorker() if use_mbrl else None
    results: dict[str, Any] = {}
    try:
        for name, p in presets.items():
            agent = teachbot_agent(p)
            flops = flops_per_action(agent)
            results[name] = {"preset": p, "gflop_per_action": flops / 1e9, "threads": {}}
            for th in threads_list:
                torch.set_num_threads(th)
                time_teachbot(agent, 1)  # warm-up
                if worker:
                    worker.time(p, 1, th)
                rows = []
                for r in range(rounds):
                    row: dict[str, Any] = {"load_before": list(os.getloadavg())}
                    order = ["teachbot", "mbrl"] if r % 2 == 0 else ["mbrl", "teachbot"]
                    row["peak_gflops"] = matmul_peak(th)
                    for who in order:
                        if who == "teachbot":
                            torch.set_num_threads(th)
                            row["teachbot_s"] = statistics.median(time_teachbot(agent, reps))
                        elif worker:
                            w = worker.time(p, reps, th)
                            if not w.get("ok"):
                                raise RuntimeError(f"mbrl worker: {w.get('error')}")
                            row["mbrl_s"] = statistics.median(w["seconds_per_action"])
                    row["peak_gflops"] = max(row["peak_gflops"], matmul_peak(th))
                    row["peak_onednn_gflops"] = onednn_peak(th)
                    torch.set_num_threads(th)
                    row.update(forward_fractions(agent, row["peak_gflops"], agent.config.horizon))
                    row["teachbot_gflops"] = flops / row["teachbot_s"] / 1e9
                    row["teachbot_frac_peak"] = row["teachbot_gflops"] / row["peak_gflops"]
                    row["teachbot_frac_onednn_peak"] = row["teachbot_gflops"] / row["peak_onednn_gflops"]
                    if "mbrl_s" in row:
                        row["mbrl_gflops"] = flops / row["mbrl_s"] / 1e9
                        row["mbrl_frac_peak"] = row["mbrl_gflops"] / row["peak_gflops"]
                        row["speedup_vs_mbrl"] = row["mbrl_s"] / row["teachbot_s"]
                    row["load_after"] = list(os.getloadavg())
                    rows.append(row)
                    print(
                        name,
                        f"threads={th}",
                        json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}),
                        flush=True,
                    )
                med = {
                    k: statistics.median(rw[k] for rw in rows) for k in rows[0] if not k.startswith("load")
                }
                results[name]["threads"][str(th)] = {"rounds": rows, "median": med}
    finally:
        if worker:
            worker.close()
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="tiny presets, 1 round: seconds")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=2, help="actions timed per planner per round (median)")
    ap.add_argument("--threads", default="1,2", help="comma-separated torch thread counts")
    ap.add_argument("--presets", default="pets_reacher,realtime")
    ap.add_argument("--no-mbrl", action="store_true", help="skip mbrl-lib (e.g. its venv is missing)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    use_mbrl = not a.no_mbrl and MBRL_PY.is_file()
    if a.smoke:
        presets, rounds, reps, threads = SMOKE, 1, 1, [1]
    else:
        presets = {k: PRESETS[k] for k in a.presets.split(",")}
        rounds, reps, threads = a.rounds, a.reps, [int(t) for t in a.threads.split(",")]
    t0 = time.time()
    res = run(presets, threads, rounds, reps, use_mbrl)
    out = {
        "benchmark": "pets planner latency per action (teachbot vs mbrl-lib 0.2.0), FLOP/s vs matmul peak",
        "smoke": a.smoke,
        "mbrl": use_mbrl,
        "wall_s": time.time() - t0,
        "clock": "process CPU time" if CLOCK is time.process_time else "wall",
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "processor": platform.processor(),
            "torch": torch.__version__,
            "python": platform.python_version(),
            "note": "shared by many agents while measured: see load_before/load_after per round",
        },
        "results": res,
    }
    if "pets_reacher" in res:
        tgt = {}
        for th, r in res["pets_reacher"]["threads"].items():
            m = r["median"]
            sp = m.get("speedup_vs_mbrl", float("nan"))
            tgt[f"threads={th}"] = {
                "issue4: frac_peak>=0.55": m["teachbot_frac_peak"] >= 0.55,
                "issue4: speedup_vs_mbrl>=1.5": sp >= 1.5,
                "issue17: frac_peak>=0.70": m["teachbot_frac_peak"] >= 0.70,
                "issue17: speedup_vs_mbrl>=2": sp >= 2.0,
            }
        out["targets"] = tgt
    if "realtime" in res:
        out.setdefault("targets", {})["realtime s/action (issue4 <= 0.1, issue17 <= 0.05)"] = {
            th: {"<=0.1": r["median"]["teachbot_s"] <= 0.1, "<=0.05": r["median"]["teachbot_s"] <= 0.05}
            for th, r in res["realtime"]["threads"].items()
        }
    path = (
        Path(a.out)
        if a.out
        else (Path("/tmp/pets_planner_smoke.json") if a.smoke else ROOT / "results" / "pets_planner.json")
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
