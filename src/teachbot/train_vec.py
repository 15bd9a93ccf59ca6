"""N independent seeds of DDPG(+HER) in one process (issue 17; the PureJaxRL idea, in torch).

``teachbot train --env arm-reach --agent ddpg --seeds N`` builds N agents exactly as N single runs
would (same initial weights, normalisers, RNG streams, buffers, HER samplers), stacks their
networks into one :class:`~teachbot.agents.ddpg.fused.DDPGCore` (weights ``(N, out, in)``, one
batched matmul per layer for all seeds) and steps one :class:`~teachbot.envs.arm.vec.ArmReachVec`
with N envs. Every seed keeps its own run folder ``<out>/s<seed>`` with the files a single run
writes (config.json, episodes.csv, eval.csv, checkpoints/last.pt, buffer.npz, report.md), so
``teachbot eval``, ``report`` and ``train --resume`` (which continues one seed with the ordinary
trainer) work on it.

Each seed is bit-identical to training it alone with :class:`teachbot.train.Trainer` (tested in
``tests/ddpg/test_ddpg_vec_seeds.py``): the same per-seed sequence of env steps, normaliser updates,
update rounds, evaluations and checkpoints, only interleaved with the other seeds'. Episodes run in
lock-step; a seed whose episode ends early (a lockdown) waits for the others, and update rounds of
the seeds that need one run together (seeds in contiguous groups). ``agent.threads = T`` (or
``seed_threads``) cuts them into T groups stepped by T threads at once, every kernel 1-threaded, so
seeds stay bit-identical while T cores work; a single thread with multi-threaded kernels
(``seed_threads=1``, ``agent.threads > 1``) may split a seed's numbers differently. For experiments:
:func:`train_seeds`. TensorBoard logs are not written (the CSVs are).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.ddpg.agent import DDPGAgent, stack_agents
from teachbot.agents.her import HERSampler
from teachbot.buffers import ReplayBuffer, UniformSampler
from teachbot.config import ConfigError, override
from teachbot.io import atomic_save_torch
from teachbot.registry import get, make_env
from teachbot.rundir import RunDir
from teachbot.train import TrainConfig, coerce_env_kwargs, episode_seed, split_sections

VEC_ENVS = ("arm-reach",)


def runs_of(gaps: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous ``(lo, hi)`` runs of True in a boolean mask."""
    out, k, n = [], 0, len(gaps)
    while k < n:
        if gaps[k]:
            j = k
            while j < n and gaps[j]:
                j += 1
            out.append((k, j))
            k = j
        else:
            k += 1
    return out


class VecTrainer:
    """Trains ``seeds`` of ``agent`` (ddpg) on ``env`` (arm-reach) in one process (module docstring)."""

    def __init__(
        self,
        env: str,
        agent: str,
        out: str | Path,
        seeds: list[int],
        overrides: dict[str, Any] | None = None,
        env_kwargs: dict[str, Any] | None = None,
        seed_threads: int | None = None,
    ):
        if env not in VEC_ENVS or agent != "ddpg":
            raise ConfigError(
                f"--seeds N trains ddpg on {', '.join(VEC_ENVS)} in one process; got env {env!r}, "
                f"agent {agent!r} (train those one seed per process)"
            )
        if len(seeds) < 1 or len(set(seeds)) != len(seeds):
            raise ConfigError(f"seeds={seeds}: need one or more distinct seeds")
        tr, ag, en = split_sections(overrides or {})
        tr = {**getattr(get("agent", agent).factory, "trainer_defaults", {}), **tr}
        base: TrainConfig = override(TrainConfig(), tr)
        self.cfgs = [dataclasses.replace(base, seed=s) for s in seeds]
        self.cfg, self.seeds, self.S = base, list(seeds), len(seeds)
        self.env_name, self.agent_name = env, agent
        self.env_kwargs = coerce_env_kwargs(env, {**(env_kwargs or {}), **en})
        self.agent_overrides = ag
        from teachbot.envs.arm.vec import ArmReachVec

        self.probe = make_env(env, **self.env_kwargs)  # spaces and compute_reward, as a single run's
        self.venv = ArmReachVec(self.S, **self.env_kwargs)
        self.eval_venv = ArmReachVec(self.S, **self.env_kwargs)
        obs_sp, act_sp = self.probe.observation_space, self.probe.action_space
        self.act_space = act_sp
        self.agents: list[DDPGAgent] = [build_agent(agent, obs_sp, act_sp, ag, s) for s in seeds]  # type: ignore[misc]
        threads = self.agents[0].config.threads
        if seed_threads is None:  # agent.threads = T: T seed groups on T threads, kernels 1-threaded
            seed_threads = max(1, threads)
        if seed_threads < 1:
            raise ConfigError(f"seed_threads={seed_threads}: must be >= 1")
        self.seed_threads = min(int(seed_threads), self.S)
        if self.seed_threads > 1 or threads == 1:
            torch.set_num_threads(1)
        else:
            print("note: agent.threads != 1 within one thread: seeds may not be bit-identical to single runs")
        # each worker sets its own OpenMP thread count: a fresh thread starts at the machine's core
        # count, and MKL/oneDNN then split small products' sums differently (found by the tests)
        self._pool = (
            ThreadPoolExecutor(self.seed_threads, initializer=torch.set_num_threads, initargs=(1,))
            if self.seed_threads > 1
            else None
        )
        self.core = stack_agents(self.agents)
        self.buffers = [ReplayBuffer(base.buffer_size, obs_sp, act_sp) for _ in seeds]
        self.rngs = [np.random.default_rng(np.random.SeedSequence([s, 7])) for s in seeds]
        if base.her_strategy != "none":
            cr = self.probe.unwrapped.compute_reward  # type: ignore[attr-defined]
            self.samplers: list[Any] = [HERSampler(cr, base.her_strategy, base.her_k) for _ in seeds]
        else:
            self.samplers = [UniformSampler() for _ in seeds]
        self.runs = [RunDir(Path(out) / f"s{s}") for s in seeds]
        n = self.S
        self.step, self.episode, self.updates = np.zeros(n, int), np.zeros(n, int), np.zeros(n, int)
        self.next_eval = np.full(n, base.eval_every or base.steps)
        self.next_ckpt = np.full(n, base.checkpoint_every)

    # -- per-seed files, as teachbot.train.Trainer writes them ---------------------------------------
    def config_dict(self, k: int) -> dict[str, Any]:
        import platform

        import gymnasium as gym

        return {
            "env": self.env_name,
            "agent": self.agent_name,
            "env_kwargs": self.env_kwargs,
            "agent_overrides": self.agent_overrides,
            "trainer": dataclasses.asdict(self.cfgs[k]),
            "agent_config": dataclasses.asdict(self.agents[k].config),
            "versions": {
                "python": platform.python_version(),
                "torch": torch.__version__,
                "numpy": np.__version__,
                "gymnasium": gym.__version__,
            },
            "vec_seeds": self.seeds,
        }

    def save_checkpoint(self, k: int) -> None:
        run = self.runs[k]
        if self.cfg.save_buffer:
            self.buffers[k].save(run.buffer_path)
        atomic_save_torch(
            run.checkpoint_path,
            {
                "agent": self.agents[k].state_dict(),
                "trainer": {
                    "step": int(self.step[k]),
                    "episode": int(self.episode[k]),
                    "updates": int(self.updates[k]),
                    "next_eval": int(self.next_eval[k]),
                    "next_ckpt": int(self.next_ckpt[k]),
                    "rng": self.rngs[k].bit_generator.state,
                    "torch_rng": torch.get_rng_state(),
                },
                "meta": {"env": self.env_name, "agent": self.agent_name, "format": 1},
            },
        )

    # -- acting, learning, evaluating --------------------------------------------------------------
    def _policy(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """mu(s) of every seed on its own env's observation: (S, d_a) float64."""
        x = torch.stack(
            [
                ag.preprocess(ag.batched_obs({k: v[i] for k, v in obs.items()}))
                for i, ag in enumerate(self.agents)
            ]
        )
        return self.core.act(x)[:, 0].cpu().numpy().astype(np.float64)

    def _update_round(self, due: np.ndarray, logs: list[dict[str, list[float]]]) -> None:
        """``gradient_steps`` stacked gradient steps for the seeds in ``due`` (as Trainer._update_round).

        With ``seed_threads`` T > 1 the due seeds are cut into T groups of about equal size, each
        stepped by its own thread: seeds share no state (rows of the stacked tensors, buffers, RNGs,
        normalisers), torch releases the GIL inside its kernels and every kernel runs 1-threaded, so
        each seed's numbers are those of training it alone while both cores work."""
        cfg = self.cfg
        due = due & (self.step >= cfg.learning_starts) & np.array([len(b) > 0 for b in self.buffers])
        idx = np.flatnonzero(due)
        if len(idx) == 0:
            return
        if self._pool is None:
            self._grad_steps(runs_of(due), logs)
            return
        groups = []
        for part in np.array_split(idx, min(self.seed_threads, len(idx))):
            mask = np.zeros(self.S, bool)
            mask[part] = True
            groups.append(runs_of(mask))
        for f in [self._pool.submit(self._grad_steps, g, logs) for g in groups]:
            f.result()  # re-raises a worker's exception here

    def _grad_steps(self, runs: list[tuple[int, int]], logs: list[dict[str, list[float]]]) -> None:
        """``gradient_steps`` steps of the seeds in ``runs`` (contiguous ``(lo, hi)`` ranges)."""
        cfg = self.cfg
        for lo, hi in runs:
            for _ in range(cfg.gradient_steps):
                ts = []
                for k in range(lo, hi):
                    batch = self.samplers[k].sample(self.buffers[k], cfg.batch_size, self.rngs[k])
                    ts.append(self.agents[k].batch_tensors(batch))
                x, act, rew, x2, done = (torch.stack([t[j] for t in ts]) for j in range(5))
                out = self.core.update(x, act, rew, x2, done, lo, hi).tolist()
                soft = []
                for k in range(lo, hi):
                    ag = self.agents[k]
                    ag.n_updates += 1
                    soft.append(ag.n_updates % ag.config.target_update_every == 0)
                    for name, v in zip(("critic_loss", "actor_loss", "q_mean"), out[k - lo]):
                        logs[k].setdefault(name, []).append(float(v))
                    self.updates[k] += 1
                for a, b in runs_of(np.array(soft)):
                    self.core.soft_update(lo + a, lo + b)

    def evaluate(self, due: np.ndarray) -> list[dict[str, Any] | None]:
        """``eval_episodes`` noise-free episodes per due seed (teachbot.train.evaluate, batched)."""
        E, n = self.cfg.eval_episodes, self.S
        rets, lens, succ, final = (np.zeros((n, E)) for _ in range(4))
        for ep in range(E):
            seeds = [episode_seed(s, ep, stream=1) if due[k] else None for k, s in enumerate(self.seeds)]
            obs, _ = self.eval_venv.reset(seed=seeds, options={"reset_mask": due})
            running = due.copy()
            while running.any():
                act = self._scale(self._policy(obs))
                obs, r, term, trunc, info = self.eval_venv.step(act)
                for k in np.flatnonzero(running).tolist():
                    rets[k, ep] += float(r[k])
                    lens[k, ep] += 1
                    if term[k] or trunc[k]:
                        running[k] = False
                        succ[k, ep] = float(info["is_success"][k])
                        final[k, ep] = float(info["distance"][k])
        out: list[dict[str, Any] | None] = []
        for k in range(n):
            if not due[k]:
                out.append(None)
                continue
            out.append(
                {
                    "success_rate": float(np.nanmean(succ[k])),
                    "return_mean": float(np.mean(rets[k])),
                    "return_std": float(np.std(rets[k])),
                    "length_mean": float(np.mean(lens[k])),
                    "final_distance_mean": float(np.nanmean(final[k])),
                }
            )
        return out

    def _scale(self, u: np.ndarray) -> np.ndarray:
        return np.stack([ag.finish_action(u[k], explore=False) for k, ag in enumerate(self.agents)])

    # -- the loop ----------------------------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        from tqdm import tqdm

        cfg, n = self.cfg, self.S
        for k, run in enumerate(self.runs):
            run.write_config(self.config_dict(k))
        bar = tqdm(
            total=n * cfg.steps, disable=not cfg.progress, unit="step", dynamic_ncols=True, mininterval=0.5
        )
        last_eval: list[dict[str, Any]] = [{} for _ in range(n)]
        t0 = time.perf_counter()
        sp = self.act_space
        try:
            while (self.step < cfg.steps).any():
                active = self.step < cfg.steps
                seeds = [
                    episode_seed(s, int(self.episode[k])) if active[k] else None
                    for k, s in enumerate(self.seeds)
                ]
                obs, _ = self.venv.reset(seed=seeds, options={"reset_mask": active})
                running = active.copy()
                ended = np.zeros(n, bool)  # episode ended by the env (not cut by the budget)
                ep_ret, ep_len = np.zeros(n), np.zeros(n, int)
                succ, lock = np.full(n, np.nan), np.zeros(n, bool)
                logs: list[dict[str, list[float]]] = [{} for _ in range(n)]
                while running.any():
                    acts = np.zeros((n, *sp.shape), sp.dtype)
                    learned = running & (self.step >= cfg.learning_starts)
                    u = self._policy(obs) if learned.any() else None
                    for k in np.flatnonzero(running).tolist():
                        if learned[k]:
                            acts[k] = self.agents[k].finish_action(u[k], explore=True)  # type: ignore[index]
                        else:
                            acts[k] = self.rngs[k].uniform(sp.low, sp.high).astype(sp.dtype)
                    nobs, r, term, trunc, info = self.venv.step(acts)
                    stepped = running.copy()
                    for k in np.flatnonzero(stepped).tolist():
                        self.step[k] += 1
                        ep_ret[k] += float(r[k])
                        ep_len[k] += 1
                        cut = bool(trunc[k]) or self.step[k] >= cfg.steps
                        o = {key: v[k] for key, v in obs.items()}
                        no = {key: v[k] for key, v in nobs.items()}
                        self.buffers[k].add(o, acts[k], float(r[k]), no, bool(term[k]), cut and not term[k])
                        if term[k] or trunc[k] or self.step[k] >= cfg.steps:
                            running[k] = False
                            ended[k] = bool(term[k] or trunc[k])
                            succ[k] = float(info["is_success"][k])
                            lock[k] = bool(info["lockdown"][k])
                    obs = nobs
                    if cfg.update_schedule == "step":
                        self._update_round(stepped & (self.step % cfg.train_every == 0), logs)
                for k in np.flatnonzero(active).tolist():
                    if not ended[k]:
                        self.buffers[k].end_episode()
                    self.episode[k] += 1
                    for name, v in self.agents[k].on_episode_end(self.buffers[k]).items():
                        logs[k].setdefault(name, []).append(float(v))
                if cfg.update_schedule == "episode":
                    self._update_round(active & (self.episode % cfg.train_every == 0), logs)
                self._end_episodes(active, ep_ret, ep_len, succ, lock, logs, last_eval)
                bar.update(int(ep_len[active].sum()))
                bar.set_postfix(sps=f"{self.step.sum() / max(time.perf_counter() - t0, 1e-9):.0f}")
        finally:
            bar.close()
            self.venv.close()
            self.eval_venv.close()
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
        from teachbot.report import write_run_report

        for run in self.runs:
            write_run_report(run.path)
        return last_eval

    def _end_episodes(
        self,
        active: np.ndarray,
        ep_ret: np.ndarray,
        ep_len: np.ndarray,
        succ: np.ndarray,
        lock: np.ndarray,
        logs: list[dict[str, list[float]]],
        last_eval: list[dict[str, Any]],
    ) -> None:
        cfg = self.cfg
        for k in np.flatnonzero(active).tolist():
            row = {
                "step": int(self.step[k]),
                "episode": int(self.episode[k]),
                "return": float(ep_ret[k]),
                "length": int(ep_len[k]),
                "success": float(succ[k]),
                "updates": int(self.updates[k]),
                **{name: float(np.mean(v)) for name, v in logs[k].items()},
            }
            if lock[k]:
                row["lockdown"] = 1.0
            self.runs[k].csv("episodes").append(row)
        due = active & ((self.step >= self.next_eval) | (self.step >= cfg.steps))
        if due.any():
            for k, res in enumerate(self.evaluate(due)):
                if res is None:
                    continue
                last_eval[k] = res
                row = {
                    "step": int(self.step[k]),
                    "episode": int(self.episode[k]),
                    "updates": int(self.updates[k]),
                    **res,
                }
                self.runs[k].csv("eval").append(row)
                while self.next_eval[k] <= self.step[k]:
                    self.next_eval[k] += cfg.eval_every or cfg.steps
        for k in np.flatnonzero(active & ((self.step >= self.next_ckpt) | (self.step >= cfg.steps))).tolist():
            self.save_checkpoint(k)
            while self.next_ckpt[k] <= self.step[k]:
                self.next_ckpt[k] += cfg.checkpoint_every


@dataclasses.dataclass
class SeedRun:
    """One trained seed of :func:`train_seeds`."""

    seed: int
    agent: DDPGAgent  # acts through the shared stacked core: act / state_dict work per seed
    checkpoint: Path  # <out>/s<seed>/checkpoints/last.pt (loads with DDPGAgent.load_state_dict)
    run_dir: Path  # <out>/s<seed>: config.json, episodes.csv, eval.csv, report.md
    last_eval: dict[str, Any]  # the final evaluation (success_rate, return_mean, ...)


def train_seeds(
    out: str | Path,
    seeds: Sequence[int],
    overrides: Mapping[str, Any] | None = None,
    env: str = "arm-reach",
    seed_threads: int | None = None,
) -> list[SeedRun]:
    """Train DDPG(+HER) seeds ``seeds`` on ``env`` in one process; each seed is bit-identical to
    ``Trainer(env, "ddpg", out / f"s{seed}", {**overrides, "seed": seed}).train()``.

    ``overrides`` are the flat keys a single run takes (trainer keys, ``agent.*``, ``env.*``, e.g.
    ``{"steps": 20000, "her_strategy": "future", "env.goal_mode": "sphere",
    "env.dynamics_randomization": True}``), without ``seed``. ``seed_threads`` (default
    ``agent.threads``, itself 1 by default) threads step the seeds in groups, each kernel 1-threaded.
    """
    ov = dict(overrides or {})
    if "seed" in ov or "trainer.seed" in ov:
        raise ConfigError(
            f"train_seeds: seed={ov.get('seed', ov.get('trainer.seed'))!r} in overrides; pass seeds="
        )
    seeds = [int(s) for s in seeds]
    t = VecTrainer(env, "ddpg", out, seeds, ov, seed_threads=seed_threads)
    res = t.train()
    return [
        SeedRun(s, t.agents[k], t.runs[k].checkpoint_path, t.runs[k].path, res[k])
        for k, s in enumerate(seeds)
    ]
