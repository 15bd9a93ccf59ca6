"""bench_gpu.py's cases for the CPU-default agents (idk-dqn, ebnn) build and run; on the CPU here, the
same builders the GPU run uses with ``"cuda"`` (the no-CUDA exit is tests/foundation's)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import bench_gpu  # noqa: E402


def test_idk_case_takes_one_sgd_step_on_a_full_replay():
    fn, dev = bench_gpu.idk_sgd_step("cpu")
    assert dev == "cpu"
    out = fn()
    assert np.isfinite(out["loss"]) and out["loss"] > 0


def test_ebnn_case_replays_with_slopes():
    fn, dev = bench_gpu.ebnn_replay("cpu", episodes=3, steps=10)
    assert dev == "cpu"
    out = fn()
    assert out["memory_transitions"] == 30 and out["loss_slope"] > 0


def test_flop_count_of_the_idk_step_is_the_networks():
    """FLOPs are counted by torch (not by hand): the numpy CPU path counts none, the torch one its matmuls."""
    import torch

    from teachbot.agents.idk_dqn.network import TorchQ

    fn, _ = bench_gpu.idk_sgd_step("cpu")
    assert bench_gpu.count_flops(fn) == 0  # numpy: invisible to torch's counter
    ag = fn.__self__
    ag.q = TorchQ(ag.q, torch.device("cpu"))
    per_row = 2 * (100 * 40 + 40 * 40 + 40 * 8)
    # forward of s' (30 rows) + forward of s + backward (2 matmuls per layer, 1 for the first)
    assert bench_gpu.count_flops(fn) >= 30 * per_row * 3
