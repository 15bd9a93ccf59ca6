"""The documented Raspberry-Pi grasper command (docs/guides/idk.md) learns to grasp at every seed.

benchmarks/bench_grasper_seeds.py runs it over 20 seeds; here 3 of them, the ones at which the
paper's strict IDK rule (``agent.idk_margin=0``) never grasped in 200 training episodes (0.0
evaluation success): with the default rule each must reach >= 0.9 both as the trained agent acts
and as the exported float16 policy acts on the numpy-only path the Pi runs.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench():
    spec = importlib.util.spec_from_file_location(
        "bench_grasper_seeds", ROOT / "benchmarks/bench_grasper_seeds.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_benchmark_runs_the_command_the_guide_documents():
    text = (ROOT / "docs/guides/idk.md").read_text()
    flat = re.sub(r"\s*\\\n\s*", " ", text)  # join the guide's continued lines
    assert bench().DOC_COMMAND in flat


def test_parse_seeds():
    assert bench().parse_seeds("0-2,200,7-8") == [0, 1, 2, 200, 7, 8]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2, 4])
def test_documented_command_grasps(seed, tmp_path):
    """About 25 CPU-s per seed. The threshold: 0.9 is what the guide promises per seed; over 20
    evaluation episodes it allows 2 misses (the runs measured reach 1.0, so a drop to 0.9 is already
    a changed result, and 0.0 is the failure this guards against)."""
    r = bench().run_seed(seed, tmp_path, [])
    assert r["train_successes"] > 0, r
    assert r["eval"] >= 0.9 and r["exported"] >= 0.9, r
