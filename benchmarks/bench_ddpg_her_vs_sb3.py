"""teachbot DDPG+HER vs stable-baselines3 DDPG + HerReplayBuffer, same hyperparameters, side by side.

For each env (FetchReach-v4, arm-reach) and seed, both implementations train with Table 4.1's
settings (3 x 256 ReLU nets, lr 9e-4, gamma 0.98, batch 256, Gaussian noise 0.2, HER future k=4,
tau 0.05, observation normalisation clipped at 5), one update round of ``episode_length`` gradient
steps after every episode (``--grad-ratio`` gradient steps per env step, the same for both; default 1), and are evaluated every
``--eval-every`` env steps on the same 20 noise-free episodes (same reset seeds for both).

Measured: eval success vs env steps; env steps to the first eval with success >= 95 %; training
gradient steps per second (wall time of the training loop, evaluations excluded); and an update-only
figure (``--update-steps`` gradient steps on the filled buffer: HER sampling + one DDPG step each).

SB3 has no counterpart of three of Table 4.1's settings: random actions with probability
eps_r = 0.2, the action L2 penalty lambda = 1 and the target clipping (they are teachbot-only);
SB3 normalises observations with ``VecNormalize(norm_obs=True, norm_reward=False, clip_obs=5)``.

    python benchmarks/bench_ddpg_her_vs_sb3.py            # full run -> benchmarks/results/ddpg_her_vs_sb3.json
    python benchmarks/bench_ddpg_her_vs_sb3.py --smoke    # < 1 minute; SB3 skipped if not installed
    python benchmarks/bench_ddpg_her_vs_sb3.py --race-only --out benchmarks/results/ddpg_her_update_race.json

``--race`` (on by default; ``--race-only`` skips the learning curves) is the issue-17 speed figure:
for each env, both implementations fill a buffer with ``--race-episodes`` random episodes, then run
``--race-rounds`` alternating rounds of ``--race-steps`` gradient steps each (HER sampling + one
DDPG step + target update, batch 256, Table 4.1 networks), timed by process CPU time and wall per
round; the ratio of the medians (SB3 / teachbot time per gradient step) is the speed-up. The
alternation puts both under the same load on the shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.registry import make_env
from teachbot.train import Trainer, episode_seed

RESULTS = Path(__file__).parent / "results" / "ddpg_her_vs_sb3.json"
HP = {
    "hidden": (256, 256, 256),
    "lr": 9e-4,
    "gamma": 0.98,
    "batch_size": 256,
    "tau": 0.05,
    "noise": 0.2,
    "her_k": 4,
    "her_strategy": "future",
    "learning_starts": 100,
}


HOT_PATH = (
    "src/teachbot/agents/ddpg",
    "src/teachbot/agents/her.py",
    "src/teachbot/buffers.py",
    "src/teachbot/train.py",
    "benchmarks/bench_ddpg_her_vs_sb3.py",
)


def git_commit() -> str | None:
    """HEAD of the checkout the benchmark runs from ("+dirty" when a file of :data:`HOT_PATH` differs)."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", *HOT_PATH],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def steps_to(curve_x: list[int], curve_y: list[float], level: float = 0.95) -> int | None:
    for x, y in zip(curve_x, curve_y):
        if y >= level:
            return int(x)
    return None


class TimedTrainer(Trainer):
    """The foundation Trainer, with evaluation wall time kept apart from training time."""

    eval_seconds = 0.0
    eval_cpu = 0.0

    def run_eval(self, tb: Any) -> dict[str, Any]:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return super().run_eval(tb)
        finally:
            self.eval_seconds += time.perf_counter() - t0
            self.eval_cpu += time.process_time() - c0


def teachbot_overrides(seed: int, steps: int, **extra: Any) -> dict[str, Any]:
    """Table 4.1 (:data:`HP`) as teachbot trainer/agent overrides, shared by the curves and the race."""
    return {
        "steps": steps,
        "seed": seed,
        "batch_size": HP["batch_size"],
        "her_strategy": HP["her_strategy"],
        "her_k": HP["her_k"],
        "checkpoint_every": 10**9,
        "save_buffer": False,
        "progress": False,
        "agent.hidden": str(HP["hidden"]),
        "agent.actor_lr": HP["lr"],
        "agent.critic_lr": HP["lr"],
        "agent.gamma": HP["gamma"],
        "agent.tau": HP["tau"],
        "agent.noise_eps": HP["noise"],
        "agent.threads": 1,
        **extra,
    }


def sb3_ddpg(env_name: str, seed: int, learning_starts: int, **extra: Any) -> Any:
    """SB3 DDPG + HerReplayBuffer with :data:`HP` on a VecNormalize'd ``env_name`` (obs clipped at 5)."""
    from stable_baselines3 import DDPG, HerReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(
        DummyVecEnv([lambda: make_env(env_name)]), norm_obs=True, norm_reward=False, clip_obs=5.0
    )
    return DDPG(
        "MultiInputPolicy",
        venv,
        learning_rate=HP["lr"],
        buffer_size=1_000_000,
        learning_starts=learning_starts,
        batch_size=HP["batch_size"],
        tau=HP["tau"],
        gamma=HP["gamma"],
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": HP["her_k"], "goal_selection_strategy": HP["her_strategy"]},
        policy_kwargs={"net_arch": list(HP["hidden"])},
        seed=seed,
        device="cpu",
        verbose=0,
        **extra,
    )


def run_teachbot(
    env: str, seed: int, steps: int, eval_every: int, grad: int, eval_eps: int, upd: int, out: Path
) -> dict[str, Any]:
    ov = teachbot_overrides(
        seed,
        steps,
        update_schedule="episode",
        train_every=1,
        gradient_steps=grad,
        learning_starts=HP["learning_starts"],
        eval_every=eval_every,
        eval_episodes=eval_eps,
    )
    t = TimedTrainer(env, "ddpg", out, ov)
    t0, c0 = time.perf_counter(), time.process_time()
    t.train()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0 - t.eval_cpu
    rows = t.run.csv("eval").rows()
    xs, ys = [int(r["step"]) for r in rows], [float(r["success_rate"]) for r in rows]
    t1, c1 = time.perf_counter(), time.process_time()
    for _ in range(upd):
        t.agent.update(t.sampler.sample(t.buffer, HP["batch_size"], t.rng))
    upd_s, upd_cpu = time.perf_counter() - t1, time.process_time() - c1
    train_s = wall - t.eval_seconds
    return {
        "steps": xs,
        "success": ys,
        "steps_to_95": steps_to(xs, ys),
        "gradient_steps": t.updates,
        "train_seconds": train_s,
        "eval_seconds": t.eval_seconds,
        "train_grad_steps_per_s": t.updates / train_s,
        "update_only_steps_per_s": upd / upd_s,
        "train_cpu_grad_steps_per_s": t.updates / cpu,
        "update_only_cpu_steps_per_s": upd / upd_cpu,
    }


def run_sb3(
    env_name: str, seed: int, steps: int, eval_every: int, grad: int, eval_eps: int, upd: int
) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    eval_env = make_env(env_name)
    n_act = eval_env.action_space.shape[0]
    model = sb3_ddpg(
        env_name,
        seed,
        HP["learning_starts"],
        train_freq=(1, "episode"),
        gradient_steps=grad,
        action_noise=NormalActionNoise(np.zeros(n_act), HP["noise"] * np.ones(n_act)),
    )
    venv = model.get_env()
    xs: list[int] = []
    ys: list[float] = []
    clock = {"eval": 0.0, "eval_cpu": 0.0}

    def evaluate() -> float:
        t0, c0 = time.perf_counter(), time.process_time()
        succ = []
        for ep in range(eval_eps):
            obs, info = eval_env.reset(seed=episode_seed(seed, ep, stream=1))
            done = False
            while not done:
                a, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
                obs, r, term, trunc, info = eval_env.step(a)
                done = term or trunc
            succ.append(float(info["is_success"]))
        clock["eval"] += time.perf_counter() - t0
        clock["eval_cpu"] += time.process_time() - c0
        return float(np.mean(succ))

    class EvalCb(BaseCallback):
        def _on_step(self) -> bool:
            n = self.model.num_timesteps
            if n % eval_every == 0:
                xs.append(n)
                ys.append(evaluate())
            return True

    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, callback=EvalCb())
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0 - clock["eval_cpu"]
    train_s = wall - clock["eval"]
    n_updates = int(model._n_updates)
    t1, c1 = time.perf_counter(), time.process_time()
    model.train(gradient_steps=upd, batch_size=HP["batch_size"])
    upd_s, upd_cpu = time.perf_counter() - t1, time.process_time() - c1
    return {
        "steps": xs,
        "success": ys,
        "steps_to_95": steps_to(xs, ys),
        "gradient_steps": n_updates,
        "train_seconds": train_s,
        "eval_seconds": clock["eval"],
        "train_grad_steps_per_s": n_updates / train_s,
        "update_only_steps_per_s": upd / upd_s,
        "train_cpu_grad_steps_per_s": n_updates / cpu,
        "update_only_cpu_steps_per_s": upd / upd_cpu,
    }


def race(env_name: str, seed: int, episodes: int, steps: int, rounds: int, tmp: Path) -> dict[str, Any]:
    """Update-only race on filled buffers (see the module docstring)."""
    ep_len = 50
    n_fill = episodes * ep_len
    ov = teachbot_overrides(
        seed, n_fill, learning_starts=n_fill, eval_every=10**9, eval_episodes=1, **{"agent.device": "cpu"}
    )
    t = Trainer(env_name, "ddpg", tmp / f"race-{env_name}-{seed}", ov)
    t.train()
    impls: dict[str, Any] = {
        "teachbot": lambda: [
            t.agent.update(t.sampler.sample(t.buffer, HP["batch_size"], t.rng)) for _ in range(steps)
        ]
    }
    try:
        model = sb3_ddpg(env_name, seed, n_fill + 1)
        model.learn(total_timesteps=n_fill)
        impls["sb3"] = lambda: model.train(gradient_steps=steps, batch_size=HP["batch_size"])
    except ImportError:
        pass
    times: dict[str, dict[str, list[float]]] = {k: {"cpu": [], "wall": []} for k in impls}
    for _ in range(rounds):
        for name, fn in impls.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            times[name]["wall"].append((time.perf_counter() - t0) / steps)
            times[name]["cpu"].append((time.process_time() - c0) / steps)
    out: dict[str, Any] = {
        "seed": seed,
        "buffer_transitions": n_fill,
        "steps_per_round": steps,
        "rounds": rounds,
    }
    for name, tt in times.items():
        out[name] = {
            "cpu_ms_per_step": [1e3 * v for v in tt["cpu"]],
            "wall_ms_per_step": [1e3 * v for v in tt["wall"]],
            "median_cpu_ms": 1e3 * float(np.median(tt["cpu"])),
            "median_wall_ms": 1e3 * float(np.median(tt["wall"])),
        }
    if "sb3" in out:
        out["speedup_cpu"] = out["sb3"]["median_cpu_ms"] / out["teachbot"]["median_cpu_ms"]
        out["speedup_wall"] = out["sb3"]["median_wall_ms"] / out["teachbot"]["median_wall_ms"]
        per_round = [s_ / t_ for s_, t_ in zip(times["sb3"]["cpu"], times["teachbot"]["cpu"])]
        out["speedup_cpu_per_round"] = per_round
    return out


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    s95 = [r["steps_to_95"] for r in runs]
    return {
        "steps_to_95": s95,
        "steps_to_95_mean": float(np.mean(s95)) if all(v is not None for v in s95) else None,
        "final_success_mean": float(np.mean([r["success"][-1] for r in runs])),
        "train_grad_steps_per_s_mean": float(np.mean([r["train_grad_steps_per_s"] for r in runs])),
        "update_only_steps_per_s_mean": float(np.mean([r["update_only_steps_per_s"] for r in runs])),
        "train_cpu_grad_steps_per_s_mean": float(np.mean([r["train_cpu_grad_steps_per_s"] for r in runs])),
        "update_only_cpu_steps_per_s_mean": float(np.mean([r["update_only_cpu_steps_per_s"] for r in runs])),
    }


def fold(res: dict[str, Any], runs_of: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Summaries of the finished runs (and the teachbot / SB3 speed ratios) into ``res``."""
    for impl, runs in runs_of.items():
        if runs:
            res[impl] = {"runs": runs, **summarise(runs)}
    if "teachbot" in res and "sb3" in res:
        tb, sb = res["teachbot"], res["sb3"]
        for key in ("train", "update_only", "train_cpu", "update_only_cpu"):
            metric = {
                "train": "train_grad_steps_per_s",
                "update_only": "update_only_steps_per_s",
                "train_cpu": "train_cpu_grad_steps_per_s",
                "update_only_cpu": "update_only_cpu_steps_per_s",
            }[key]
            res[f"speedup_{key}"] = tb[f"{metric}_mean"] / sb[f"{metric}_mean"]
    return res


def save(result: dict[str, Any], out: Path, load: list[list[float]], partial: bool) -> None:
    result["loadavg"] = load + [list(os.getloadavg())]
    result["partial"] = partial
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out)


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    envs = list(result["envs"])
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 3.8), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for impl, color in (("teachbot", "C0"), ("sb3", "C1")):
            runs = result["envs"][env].get(impl, {}).get("runs", [])
            for i, r in enumerate(runs):
                ax.plot(r["steps"], r["success"], color=color, alpha=0.7, label=impl if i == 0 else None)
        ax.axhline(0.95, color="gray", lw=0.5, ls="--")
        ax.set(
            xlabel="env steps",
            ylabel="eval success rate",
            title=f"{env}: DDPG+HER (3 seeds each)",
            ylim=(-0.05, 1.05),
        )
        ax.legend()
    savefig(fig, path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="tiny budget (< 1 min), SB3 skipped if absent")
    p.add_argument("--envs", default="FetchReach-v4,arm-reach")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--fetch-steps", type=int, default=3000)
    p.add_argument("--arm-steps", type=int, default=10000)
    p.add_argument("--eval-every", type=int, default=250)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--update-steps", type=int, default=300)
    p.add_argument(
        "--grad-ratio", type=float, default=1.0, help="gradient steps per env step (both implementations)"
    )
    p.add_argument("--race-only", action="store_true", help="only the update-only race (no learning curves)")
    p.add_argument("--no-race", action="store_true", help="skip the update-only race")
    p.add_argument("--race-episodes", type=int, default=40)
    p.add_argument("--race-steps", type=int, default=50)
    p.add_argument("--race-rounds", type=int, default=10)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--merge", action="store_true", help="keep other envs already in the output JSON")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        import stable_baselines3

        sb3_version: str | None = stable_baselines3.__version__
    except ImportError:
        sb3_version = None
        print("stable-baselines3 is not installed: SB3 runs skipped (pip install -e '.[bench]')")
    envs = a.envs.split(",")
    if a.smoke:
        envs, a.seeds, a.eval_every, a.eval_episodes, a.update_steps = ["FetchReach-v4"], 1, 100, 2, 20
        a.fetch_steps = 200
        a.race_episodes, a.race_steps, a.race_rounds = 4, 5, 2
        out = a.out or Path(tempfile.gettempdir()) / "ddpg_her_vs_sb3_smoke.json"
    else:
        out = a.out or RESULTS
    result: dict[str, Any] = {"envs": {}}
    if a.merge and out.is_file():
        result = json.loads(out.read_text())
    result.update(
        {
            "hyperparameters": {k: list(v) if isinstance(v, tuple) else v for k, v in HP.items()},
            "smoke": a.smoke,
            "sb3_version": sb3_version,
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
            "python": platform.python_version(),
            "git_commit": git_commit(),
            "note": f"{a.grad_ratio} gradient steps per env step for both (after each episode); "
            "train_grad_steps_per_s excludes evaluation time; *_cpu_* rates divide by process CPU "
            "time (robust to the shared machine's load); machine shared, see loadavg",
        }
    )
    load: list[list[float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        if not a.no_race:
            result["race"] = result.get("race", {}) if a.merge else {}
            for env in envs:
                load.append(list(os.getloadavg()))
                r = race(env, 0, a.race_episodes, a.race_steps, a.race_rounds, Path(tmp))
                r["loadavg_before"], r["loadavg_after"] = load[-1], list(os.getloadavg())
                result["race"][env] = r
                save(result, out, load, partial=True)
                print(
                    f"{env} update race: teachbot {r['teachbot']['median_cpu_ms']:.2f} ms CPU/step"
                    + (
                        f", SB3 {r['sb3']['median_cpu_ms']:.2f} -> x{r['speedup_cpu']:.2f} CPU, "
                        f"x{r['speedup_wall']:.2f} wall"
                        if "sb3" in r
                        else ""
                    )
                    + f" (load {load[-1][0]:.1f})",
                    flush=True,
                )
        for env in [] if a.race_only else envs:
            probe = make_env(env)
            ep_len = getattr(probe, "max_episode_steps", None) or probe.spec.max_episode_steps  # type: ignore[union-attr]
            probe.close()
            steps = a.fetch_steps if env.startswith("Fetch") else a.arm_steps
            grad = 10 if a.smoke else max(1, int(round(a.grad_ratio * int(ep_len))))
            res: dict[str, Any] = {
                "env_steps": steps,
                "episode_length": int(ep_len),
                "gradient_steps_per_episode": grad,
            }
            impls = ["teachbot"] + (["sb3"] if sb3_version else [])
            runs_of: dict[str, list[dict[str, Any]]] = {impl: [] for impl in impls}
            for seed in range(a.seeds):  # interleaved, so both see the same (shared-machine) load
                for impl in impls:
                    load.append(list(os.getloadavg()))
                    t0 = time.perf_counter()
                    if impl == "teachbot":
                        r = run_teachbot(
                            env,
                            seed,
                            steps,
                            a.eval_every,
                            grad,
                            a.eval_episodes,
                            a.update_steps,
                            Path(tmp) / f"{env}-{seed}",
                        )
                    else:
                        r = run_sb3(env, seed, steps, a.eval_every, grad, a.eval_episodes, a.update_steps)
                    r["seed"], r["wall_seconds"], r["loadavg_before"] = (
                        seed,
                        time.perf_counter() - t0,
                        load[-1],
                    )
                    runs_of[impl].append(r)
                    result["envs"][env] = fold(res, runs_of)
                    save(result, out, load, partial=True)  # a killed run keeps what finished
                    print(
                        f"{env} {impl} seed {seed}: steps to 95% {r['steps_to_95']}, final {r['success'][-1]:.2f}, "
                        f"train {r['train_grad_steps_per_s']:.1f} grad steps/s, update-only "
                        f"{r['update_only_steps_per_s']:.1f}/s (CPU time: train {r['train_cpu_grad_steps_per_s']:.1f}/s, "
                        f"update {r['update_only_cpu_steps_per_s']:.1f}/s), load {load[-1][0]:.1f}",
                        flush=True,
                    )
            fold(res, runs_of)
            result["envs"][env] = res
            save(result, out, load, partial=True)
    save(result, out, load, partial=False)
    if not a.smoke and not a.race_only:
        plot(result, out.with_suffix(".png"))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
