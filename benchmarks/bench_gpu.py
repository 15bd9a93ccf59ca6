"""teachbot's torch hot paths on a CUDA GPU, against that GPU's own float32 matmul peak (issue 17).

Measured, each as achieved FLOP/s (FLOPs counted by ``torch.utils.flop_counter.FlopCounterMode``
on the same call, so nothing is estimated by hand) and as a fraction of the peak of a 8192^2
float32 matmul on the same GPU (TF32 off, so the peak and the workloads use the same arithmetic):

* PETS planning, one action at the PETS paper's reacher settings (ensemble 5 x 4 x 200, 20
  particles, CEM 400/40 x 5, H 25; ``--preset`` picks another of bench_pets_planner's presets);
* one DDPG+HER update at Table 4.1's settings (3 x 256 nets, batch 256; the fused update);
* one training step of the perception embedding network (the TCN model of Teaching Real Robots, 64^2 images, batch
  ``--perception-batch``; forward + backward + Adam);
* the small agents whose default device is the CPU (latency-bound nets), timed on the GPU *and*
  on the CPU (``cpu_ms_per_call``, their default path) so the JSON shows whether ``device=cuda``
  pays: one ``idk-dqn`` SGD step (the 100-40-40-8 net of Robotic Grasper using Raspberry Pi, batch 30, from a full 1,000-transition
  replay; the CPU runs it in numpy) and one ``ebnn`` episode replay (2 sweeps x 60 Adam steps with
  Tangent-Prop slopes over 20 memorised 50-step episodes, random action models).

Times are medians of ``--reps`` calls after warm-up, each bracketed by ``torch.cuda.synchronize``.
Without a CUDA device the script prints why and exits 0 (CI runs it that way; ``--smoke`` too).

    python benchmarks/bench_gpu.py            # on a GPU machine -> benchmarks/results/gpu.json
    python benchmarks/bench_gpu.py --smoke    # tiny sizes (also on a GPU), JSON to the temp dir
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

RESULTS = Path(__file__).parent / "results" / "gpu.json"


def cuda_time(fn: Callable[[], Any], reps: int, warmup: int = 2) -> float:
    """Median seconds per call of ``fn`` on the GPU."""
    for _ in range(warmup):
        fn()
    torch.cuda.synchronize()
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        torch.cuda.synchronize()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def cpu_time(fn: Callable[[], Any], reps: int, warmup: int = 2) -> float:
    """Median wall seconds per call of ``fn`` on the CPU (torch threads as the caller left them)."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def count_flops(fn: Callable[[], Any]) -> int:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc:
        fn()
    return int(fc.get_total_flops())


def matmul_peak(n: int, reps: int) -> float:
    a, b = torch.randn(n, n, device="cuda"), torch.randn(n, n, device="cuda")
    return 2 * n**3 / cuda_time(lambda: a @ b, reps) / 1e9


def pets_planning(preset: dict[str, Any], reps: int) -> tuple[Callable[[], Any], str]:
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_pets_planner import arm_obs, teachbot_agent

    agent = teachbot_agent({**preset, "device": "cuda"})
    obs = arm_obs()
    return (lambda: agent.act(obs, explore=True)), str(agent.model.weights[0].device)


def ddpg_update(hidden: tuple[int, ...], batch: int) -> tuple[Callable[[], Any], str]:
    from gymnasium import spaces

    from teachbot.agents.ddpg import DDPGAgent, DDPGConfig

    box = lambda n: spaces.Box(-5, 5, (n,), np.float32)  # noqa: E731
    obs = spaces.Dict({"observation": box(8), "achieved_goal": box(3), "desired_goal": box(3)})
    ag = DDPGAgent(obs, spaces.Box(-1, 1, (4,), np.float32), DDPGConfig(hidden=hidden, device="cuda"), 0)
    g = torch.Generator(device="cuda").manual_seed(0)
    dev = ag.device
    x, x2 = torch.randn(batch, 11, device=dev, generator=g), torch.randn(batch, 11, device=dev, generator=g)
    a = torch.rand(batch, 4, device=dev, generator=g) * 2 - 1
    r, d = -torch.ones(batch, device=dev), torch.zeros(batch, device=dev)
    return (lambda: ag.core.update(x[None], a[None], r[None], x2[None], d[None])), str(dev)


def perception_step(batch: int, image_size: int) -> tuple[Callable[[], Any], str]:
    from teachbot.perception.model import EmbeddingConfig, build_model

    model = build_model(EmbeddingConfig(image_size=image_size), seed=0).cuda()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    imgs = torch.rand(3 * batch, 3, image_size, image_size, device="cuda")

    def step() -> None:
        y = model(imgs)
        anc, pos, neg = y[:batch], y[batch : 2 * batch], y[2 * batch :]
        loss = torch.relu((anc - pos).pow(2).sum(1) - (anc - neg).pow(2).sum(1) + 0.2).mean()  # TCN triplet
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step, "cuda"


def idk_sgd_step(device: str, replay: int = 1000) -> tuple[Callable[[], Any], str]:
    from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
    from teachbot.envs.grasp_grid import GraspGridEnv

    env = GraspGridEnv(10)
    ag = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(device=device), seed=0)
    rng = np.random.default_rng(0)
    ag.r_obs[:] = rng.random(ag.r_obs.shape) < 0.3
    ag.r_next[:] = rng.random(ag.r_next.shape) < 0.3
    ag.r_act[:], ag.r_rew[:] = rng.integers(0, 8, replay), -1.0
    ag.r_size = replay
    return ag.train_step, str(ag.device)


def ebnn_replay(device: str, episodes: int = 20, steps: int = 50) -> tuple[Callable[[], Any], str]:
    from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig
    from teachbot.agents.ebnn.models import ActionModels
    from teachbot.agents.ebnn.nets import PerActionMLP
    from teachbot.envs.nav.marker import NavMarkerEnv

    env = NavMarkerEnv()
    D, A = int(env.observation_space.shape[0]), int(env.action_space.n)  # type: ignore[index, attr-defined]
    models = ActionModels(PerActionMLP(A, D, 15, D + 1, torch.Generator().manual_seed(0)), 0.1)
    for prm in models.net.parameters():
        prm.requires_grad_(False)
    ag = EBNNAgent(
        env.observation_space, env.action_space, EBNNConfig(device=device, fit_steps=0), 0, models=models
    )
    rng = np.random.default_rng(0)
    for _ in range(episodes):  # memorise (fit_steps=0: no fitting yet), then time a full replay
        r = np.zeros(steps, np.float32)
        r[-1] = 100.0
        obs = rng.random((steps, D), dtype=np.float32)
        ag.add_episode(obs, rng.integers(0, A, steps), r, rng.random((steps, D), dtype=np.float32), True)
    ag.config = EBNNConfig(device=device)  # the default 2 sweeps x 60 steps
    return ag.replay, str(ag.device)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--preset", default="pets_reacher")
    p.add_argument("--perception-batch", type=int, default=64)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    if not torch.cuda.is_available():
        print("bench_gpu: no CUDA device visible to torch (torch.cuda.is_available() is False): skipped")
        return 0
    torch.backends.cuda.matmul.allow_tf32 = False  # float32 arithmetic, as the peak below
    torch.backends.cudnn.allow_tf32 = False
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_pets_planner import PRESETS, SMOKE

    out = a.out or (Path(tempfile.gettempdir()) / "gpu_smoke.json" if a.smoke else RESULTS)
    reps = 2 if a.smoke else a.reps
    peak = matmul_peak(2048 if a.smoke else 8192, reps)
    preset = SMOKE["tiny"] if a.smoke else PRESETS[a.preset]
    cases = {
        f"pets_plan_{'tiny' if a.smoke else a.preset}": pets_planning(preset, reps),
        "ddpg_update": ddpg_update((32, 32) if a.smoke else (256, 256, 256), 64 if a.smoke else 256),
        "perception_train_step": perception_step(8 if a.smoke else a.perception_batch, 64),
        "idk_dqn_sgd_step": idk_sgd_step("cuda"),
        "ebnn_replay": ebnn_replay("cuda", 3 if a.smoke else 20, 10 if a.smoke else 50),
    }
    # the CPU default of the latency-bound agents, timed beside their GPU figure
    cpu_cases = {
        "idk_dqn_sgd_step": idk_sgd_step("cpu"),
        "ebnn_replay": ebnn_replay("cpu", 3 if a.smoke else 20, 10 if a.smoke else 50),
    }
    res: dict[str, Any] = {
        "gpu": torch.cuda.get_device_name(0),
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "python": platform.python_version(),
        "smoke": a.smoke,
        "matmul_peak_gflops": peak,
        "tf32": False,
        "cases": {},
    }
    for name, (fn, dev) in cases.items():
        flops = count_flops(fn)
        sec = cuda_time(fn, reps)
        res["cases"][name] = {
            "device": dev,
            "ms_per_call": 1e3 * sec,
            "gflop_per_call": flops / 1e9,
            "gflops": flops / sec / 1e9,
            "frac_of_peak": flops / sec / 1e9 / peak,
        }
        c = res["cases"][name]
        if name in cpu_cases:
            c["cpu_ms_per_call"] = 1e3 * cpu_time(cpu_cases[name][0], reps)
            c["cpu_over_gpu"] = c["cpu_ms_per_call"] / c["ms_per_call"]
        print(
            f"{name}: {c['ms_per_call']:.2f} ms, {c['gflop_per_call']:.2f} GFLOP, "
            f"{c['gflops']:.0f} GFLOP/s = {100 * c['frac_of_peak']:.1f} % of the {peak:.0f} GFLOP/s peak"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
