"""Every benchmark script runs in its --smoke mode (seconds) and writes a JSON with figures.

The full benchmarks are not run by CI (they take minutes to hours and need a quiet machine);
this catches a benchmark that no longer runs against the current code. Outputs go to tmp_path,
never over the committed ``benchmarks/results``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# script -> (extra arguments, JSON it writes); {out} is the test's temporary directory
CASES = {
    "bench_arm_env.py": (["--out", "{out}/arm.json"], "arm.json"),
    "bench_ddpg_her_vs_sb3.py": (["--out", "{out}/ddpg.json"], "ddpg.json"),
    "bench_idk_inference.py": (["--out", "{out}/idk.json"], "idk.json"),
    "bench_idk_fair.py": (["--out", "{out}/fair.json"], "fair.json"),
    "bench_perception.py": (["--out", "{out}"], "perception_smoke.json"),
    "bench_perception_arm.py": (["--out", "{out}"], "perception_arm_smoke.json"),
    "bench_pets_planner.py": (["--out", "{out}/pets.json", "--no-mbrl"], "pets.json"),
    "bench_demo.py": (["--out", "{out}/demo.json", "--runs", "{out}/runs"], "demo.json"),
    "bench_teach_goals.py": (["--out", "{out}", "--workers", "1"], "any-smoke/summary.json"),
    "bench_vec_seeds.py": (["--out", "{out}/vec.json"], "vec.json"),
    "bench_grasper_seeds.py": (["--out", "{out}/grasper.json", "--runs", "{out}/runs"], "grasper.json"),
    "hostile_inputs.py": (["--out", "{out}/hostile.json"], "hostile.json"),
    "calib_ebnn_obstacles.py": (["--out", "{out}"], "stage2.json"),
    "ebnn_confirm.py": (["--out", "{out}"], "summary.json"),
}
# scripts with a smoke mode that are not named bench_*: covered like the benchmarks
OTHER_SMOKE = {"hostile_inputs.py", "calib_ebnn_obstacles.py", "ebnn_confirm.py"}
# bench_gpu.py needs CUDA to produce figures; without it the script must say so and exit 0
# (test_gpu_benchmark_without_cuda below); bench_nav_env.py prints instead of writing JSON.
NOT_JSON = {"bench_nav_env.py", "bench_gpu.py"}


def test_every_benchmark_script_is_covered():
    scripts = {p.name for p in (ROOT / "benchmarks").glob("bench_*.py")} | OTHER_SMOKE
    assert scripts - set(CASES) <= NOT_JSON, "a new benchmark needs a smoke case here"
    assert all((ROOT / "benchmarks" / s).is_file() for s in OTHER_SMOKE)


# smoke runs that train for 9 s of CPU or more (measured one by one): the slow tier only
SLOW = {
    "bench_ddpg_her_vs_sb3.py",
    "bench_perception.py",
    "bench_perception_arm.py",
    "bench_vec_seeds.py",
    "bench_teach_goals.py",
    "bench_grasper_seeds.py",
    "bench_idk_fair.py",
    "hostile_inputs.py",  # 12 cases, each a fresh process (about 20 s of CPU)
    "ebnn_confirm.py",  # 2 quick seeds of 4 experiments (about 40 s of CPU)
}


@pytest.mark.parametrize(
    "script", [pytest.param(s, marks=pytest.mark.slow) if s in SLOW else s for s in sorted(CASES)]
)
def test_benchmark_smoke(script, tmp_path):
    args, produced = CASES[script]
    args = [a.format(out=tmp_path) for a in args]
    before = {p: p.stat().st_mtime for p in (ROOT / "benchmarks" / "results").glob("*")}
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), "--smoke", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MUJOCO_GL": "osmesa"},
    )
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads((tmp_path / produced).read_text())
    assert data, "empty benchmark result"
    after = {p: p.stat().st_mtime for p in (ROOT / "benchmarks" / "results").glob("*")}
    assert after == before, "a smoke run touched the committed benchmark results"


def test_nav_env_benchmark_smoke():
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_nav_env.py"), "--smoke"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0 and "steps" in r.stdout.lower(), r.stdout + r.stderr[-2000:]


def test_gpu_benchmark_without_cuda(tmp_path):
    import torch

    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_gpu.py"),
            "--smoke",
            "--out",
            str(tmp_path / "g.json"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    if torch.cuda.is_available():
        assert json.loads((tmp_path / "g.json").read_text()), "empty GPU benchmark result"
    else:  # the clean skip: one line saying why, and no result file
        assert "no CUDA device" in r.stdout and not (tmp_path / "g.json").exists()


@pytest.mark.slow
def test_teach_goals_camera_set_smoke(tmp_path):
    """bench_teach_goals.py --set camera (the goal-pose search under camera moves) runs and reports
    finite figures for each condition: an estimate error under the arm's reach and Spearman values."""
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_teach_goals.py"), "--set", "camera", "--smoke",
         "--out", str(tmp_path), "--workers", "1"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600, env={**os.environ, "MUJOCO_GL": "osmesa"},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads((tmp_path / "camera-smoke" / "summary.json").read_text())
    assert [row["camera"] for row in data["runs"]] == ["clean", "moved-101"]
    for row in data["runs"]:
        assert 0 <= row["estimate_error_m"] < 0.4 and -1 <= row["pose_spearman_within_8cm"] <= 1
    assert (tmp_path / "camera-smoke" / "estimate_by_camera.png").is_file()
