"""Deploy every seed's learned policy of a ``sim2real`` experiment on the fake "real" arm over HTTP.

Issue 18 item 4 (Table 4.2 over HTTP): one ``teachbot robot serve-fake --real`` server process on a
free loopback port, then per seed ``teachbot deploy SEED/plain --robot http://127.0.0.1:PORT
--episodes N --seed S --compare-sim`` (moves to completion). Per seed: mean final distance over
HTTP and, on the same goals, of the same policy on ``arm-reach-real`` in process (no HTTP); over
the seeds: the HTTP mean with a 95 % t-interval and the per-seed HTTP - in-process difference
(mean, 95 % t-interval: it should include 0 if HTTP adds no error).

    python benchmarks/sim2real_http.py runs/i18/sim2real_r2 --out runs/i18/deploy_r2 \
        --json benchmarks/results/sim2real_r2_http.json [--episodes 20] [--seed 12345]
    python benchmarks/sim2real_http.py EXP --out DIR --json F --smoke     # 2 episodes per seed

``--out`` must not exist (nothing is overwritten). The deploy folders keep every step.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from teachbot.stats import mean_ci


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(port: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"serve-fake exited with {proc.returncode} before serving")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                return
        except OSError:
            time.sleep(0.2)
    raise TimeoutError(f"serve-fake did not listen on port {port} within {timeout} s")


def t95(x: np.ndarray) -> list[float]:
    """Student-t 95 % interval of the mean (``teachbot.stats.mean_ci``; NaN for fewer than 2)."""
    m, h = mean_ci(np.asarray(x, float))
    return [float(m - h), float(m + h)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("experiment", type=Path, help="a sim2real experiment folder (seeds/N/plain)")
    ap.add_argument("--out", type=Path, required=True, help="new folder for the deployments")
    ap.add_argument("--json", type=Path, required=True, help="where to write the summary")
    ap.add_argument("--condition", default="plain", help="which learned policy (plain or dynrand)")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=12345, help="deploy's goal seed (the same for every run)")
    ap.add_argument("--smoke", action="store_true", help="2 episodes per seed")
    ap.add_argument(
        "--move-ticks",
        type=int,
        help="control periods per move (1 = the sim's 50 ms step; default: to completion, as a real arm)",
    )
    a = ap.parse_args(argv)
    if a.out.exists():
        ap.error(f"--out {str(a.out)!r} exists: choose a new folder")
    runs = sorted(
        (d for d in (a.experiment / "seeds").glob(f"*/{a.condition}") if (d / "checkpoints").is_dir()),
        key=lambda d: int(d.parent.name),
    )
    if not runs:
        ap.error(f"{str(a.experiment)!r}: no seeds/*/{a.condition} run with checkpoints")
    episodes = 2 if a.smoke else a.episodes
    a.out.mkdir(parents=True)
    port = free_port()
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    cli = [sys.executable, "-m", "teachbot.cli"]
    log = open(a.out / "server.log", "w")
    server = subprocess.Popen(
        [*cli, "robot", "serve-fake", "--real", "--port", str(port)], stdout=log, stderr=log, env=env
    )
    per_seed = []
    try:
        wait_port(port, server)
        for run in runs:
            seed = int(run.parent.name)
            dest = a.out / f"s{seed}"
            t0, c0 = time.perf_counter(), os.times()
            r = subprocess.run(
                [*cli, "deploy", str(run), "--robot", f"http://127.0.0.1:{port}", "--episodes", str(episodes)]
                + ["--seed", str(a.seed), "--compare-sim", "--out", str(dest)]
                + (["--move-ticks", str(a.move_ticks)] if a.move_ticks else []),
                capture_output=True,
                text=True,
                env=env,
            )
            c1 = os.times()
            (a.out / f"s{seed}.log").write_text(r.stdout + r.stderr)
            if r.returncode != 0:
                raise RuntimeError(f"deploy of {run} failed ({r.returncode}): {r.stderr[-2000:]}")
            robot = json.loads((dest / "robot" / "deploy.json").read_text())
            sim = json.loads((dest / "sim_arm-reach-real.json").read_text())
            row = {
                "seed": seed,
                "http_cm": 100 * robot["final_distance_mean"],
                "inproc_real_cm": 100 * sim["final_distance_mean"],
                "http_success": robot["success_rate"],
                "inproc_success": sim["success_rate"],
                "wall_s": time.perf_counter() - t0,
                "deploy_cpu_s": (c1.children_user + c1.children_system)
                - (c0.children_user + c0.children_system),
            }
            per_seed.append(row)
            print(json.dumps(row), flush=True)
    finally:
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
    h = np.array([r["http_cm"] for r in per_seed])
    d = h - np.array([r["inproc_real_cm"] for r in per_seed])
    out = {
        "experiment": str(a.experiment),
        "condition": a.condition,
        "episodes_per_seed": episodes,
        "goal_seed": a.seed,
        "move_ticks": a.move_ticks,
        "per_seed": per_seed,
        "http_mean_cm": float(h.mean()),
        "http_t95": t95(h),
        "diff_mean_cm": float(d.mean()),
        "diff_t95": t95(d),
        "load_end": list(os.getloadavg()),
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("http_mean_cm", "http_t95", "diff_mean_cm", "diff_t95")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
