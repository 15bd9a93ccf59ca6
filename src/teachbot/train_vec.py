"""N independent seeds of DDPG(+HER) in one process (the PureJaxRL idea, in torch).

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
:func:`train_seeds`. TensorBoard logs and evaluation videos are not written (the CSVs are).

The loop is the single run's: every seed is a :class:`~teachbot.train.Trainer` (its agent, buffer,
sampler, generator, counters and run folder), the seeds' envs are the slots of one batched
:func:`~teachbot.rollout.rollout_batch`, and :class:`~teachbot.train.TrainLoop` does each seed's
storing, logging, evaluating and checkpointing as it does for one seed. Only three things are
batched across seeds: acting (one stacked forward pass), update rounds (stacked gradient steps)
and evaluations (the due seeds' episodes on one vector env).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.agents.ddpg.agent import DDPGAgent, stack_agents
from teachbot.config import ConfigError
from teachbot.registry import make_env
from teachbot.rollout import VectorEnvSlots, rollout_batch
from teachbot.rundir import RunDir
from teachbot.train import Trainer, TrainLoop, coerce_env_kwargs, split_sections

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


class _SeedsBehaviour:
    """The seeds' behaviour policy: a seed still warming up acts at random (its trainer's
    generator), the others through one stacked forward pass with their exploration noise."""

    def __init__(self, vec: VecTrainer, envs: VectorEnvSlots, explore: bool):
        self.vec, self.envs, self.explore = vec, envs, explore

    def reset_slot(self, slot: int) -> None:
        self.vec.trainers[slot].agent.reset()

    def act_batch(self, obs: list[Any], slots: list[int], explore: bool) -> list[Any]:
        trainers = self.vec.trainers
        learned = [k for k in slots if not (self.explore and trainers[k].warming_up)]
        means = self.vec.policy_means(self.envs.obs) if learned else None
        actions = []
        for k in slots:
            if means is not None and k in learned:
                actions.append(self.vec.agents[k].finish_action(means[k], explore=self.explore))
            else:
                actions.append(trainers[k].random_action())
        return actions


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
        trainer_values, agent_values, env_values = split_sections(overrides or {})
        self.seeds, self.n_seeds = list(seeds), len(seeds)
        self.env_name, self.agent_name = env, agent
        self.env_kwargs = coerce_env_kwargs(env, {**(env_kwargs or {}), **env_values})
        from teachbot.envs.arm.vec import ArmReachVec

        self.probe = make_env(env, **self.env_kwargs)  # spaces and compute_reward, as a single run's
        self.venv = ArmReachVec(self.n_seeds, **self.env_kwargs)
        self.eval_venv = ArmReachVec(self.n_seeds, **self.env_kwargs)
        self.act_space = self.probe.action_space
        flat = {
            **trainer_values,
            **{f"agent.{key}": value for key, value in agent_values.items()},
        }
        self.trainers = [
            Trainer(
                env, agent, Path(out) / f"s{s}", {**flat, "seed": s}, self.env_kwargs, envs=(self.probe, None)
            )
            for s in seeds
        ]
        self.cfg = self.trainers[0].cfg
        threads = self.agents[0].config.threads
        if seed_threads is None:  # agent.threads = T: T seed groups on T threads, kernels 1-threaded
            seed_threads = max(1, threads)
        if seed_threads < 1:
            raise ConfigError(f"seed_threads={seed_threads}: must be >= 1")
        self.seed_threads = min(int(seed_threads), self.n_seeds)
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

    # -- the seeds' trainers ----------------------------------------------------------------------
    @property
    def agents(self) -> list[DDPGAgent]:
        return [trainer.agent for trainer in self.trainers]  # type: ignore[misc]

    @property
    def runs(self) -> list[RunDir]:
        return [trainer.run for trainer in self.trainers]

    @property
    def updates(self) -> np.ndarray:
        return np.array([trainer.updates for trainer in self.trainers])

    def config_dict(self, k: int) -> dict[str, Any]:
        """Seed k's config.json: a single run's, plus the seeds trained with it."""
        return {**self.trainers[k].config_dict(), "vec_seeds": self.seeds}

    # -- acting, learning, evaluating --------------------------------------------------------------
    def policy_means(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """mu(s) of every seed on its own env's observation: (S, d_a) float64."""
        x = torch.stack(
            [
                agent.preprocess(agent.batched_obs({key: value[i] for key, value in obs.items()}))
                for i, agent in enumerate(self.agents)
            ]
        )
        return self.core.act(x)[:, 0].cpu().numpy().astype(np.float64)

    def update_round(self, slots: list[int], logs: list[dict[str, list[float]]]) -> None:
        """``gradient_steps`` stacked gradient steps for the seeds in ``slots`` (as
        :meth:`Trainer.update_round` does for one: only seeds whose learning has started).

        With ``seed_threads`` T > 1 the due seeds are cut into T groups of about equal size, each
        stepped by its own thread: seeds share no state (rows of the stacked tensors, buffers, RNGs,
        normalisers), torch releases the GIL inside its kernels and every kernel runs 1-threaded, so
        each seed's numbers are those of training it alone while both cores work."""
        cfg = self.cfg
        due = np.zeros(self.n_seeds, bool)
        for k in slots:
            trainer = self.trainers[k]
            due[k] = trainer.step >= cfg.learning_starts and len(trainer.buffer) > 0
        idx = np.flatnonzero(due)
        if len(idx) == 0:
            return
        if self._pool is None:
            self._grad_steps(runs_of(due), logs)
            return
        groups = []
        for part in np.array_split(idx, min(self.seed_threads, len(idx))):
            mask = np.zeros(self.n_seeds, bool)
            mask[part] = True
            groups.append(runs_of(mask))
        for future in [self._pool.submit(self._grad_steps, group, logs) for group in groups]:
            future.result()  # re-raises a worker's exception here

    def _grad_steps(self, runs: list[tuple[int, int]], logs: list[dict[str, list[float]]]) -> None:
        """``gradient_steps`` steps of the seeds in ``runs`` (contiguous ``(lo, hi)`` ranges)."""
        cfg = self.cfg
        for lo, hi in runs:
            for _ in range(cfg.gradient_steps):
                tensors = []
                for k in range(lo, hi):
                    trainer = self.trainers[k]
                    batch = trainer.sampler.sample(trainer.buffer, cfg.batch_size, trainer.rng)
                    tensors.append(trainer.agent.batch_tensors(batch))  # type: ignore[attr-defined]
                x, act, rew, x2, done = (
                    torch.stack([seed_batch[j] for seed_batch in tensors]) for j in range(5)
                )
                losses = self.core.update(x, act, rew, x2, done, lo, hi).tolist()
                soft = []
                for k in range(lo, hi):
                    agent = self.agents[k]
                    agent.n_updates += 1
                    soft.append(agent.n_updates % agent.config.target_update_every == 0)
                    for name, value in zip(("critic_loss", "actor_loss", "q_mean"), losses[k - lo]):
                        logs[k].setdefault(name, []).append(float(value))
                    self.trainers[k].updates += 1
                for a, b in runs_of(np.array(soft)):
                    self.core.soft_update(lo + a, lo + b)

    def evaluate(self, slots: list[int]) -> list[dict[str, Any]]:
        """``eval_episodes`` noise-free episodes of each seed in ``slots`` (teachbot.train.evaluate,
        batched on the eval vector env), each recorded in its seed's eval.csv; their figures."""
        episodes = self.cfg.eval_episodes
        envs = VectorEnvSlots(self.eval_venv, self.act_space)
        results = rollout_batch(
            envs,
            _SeedsBehaviour(self, envs, explore=False),
            n_episodes=[episodes if k in slots else 0 for k in range(self.n_seeds)],
            seed=self.seeds,
            stream=1,
            explore=False,
        )
        return [self.trainers[k].record_eval(results[k].summary(), None) for k in slots]

    # -- the loop ----------------------------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        """Train every seed to ``steps``; each seed's final evaluation figures."""
        from tqdm import tqdm

        cfg, trainers = self.cfg, self.trainers
        for k, run in enumerate(self.runs):
            run.write_config(self.config_dict(k))
        bar = tqdm(
            total=self.n_seeds * cfg.steps,
            initial=sum(trainer.step for trainer in trainers),
            disable=not cfg.progress,
            unit="step",
            dynamic_ncols=True,
            mininterval=0.5,
        )
        loop = TrainLoop(trainers, self.update_round, self.evaluate, [None] * self.n_seeds, bar)
        envs = VectorEnvSlots(self.venv, self.act_space)
        try:
            try:
                rollout_batch(
                    envs,
                    _SeedsBehaviour(self, envs, explore=True),
                    n_steps=[cfg.steps - trainer.step for trainer in trainers],
                    seed=self.seeds,
                    stream=0,
                    first_episode=[trainer.episode for trainer in trainers],
                    explore=True,
                    callbacks=[loop],
                )
            finally:
                bar.close()
                self.venv.close()
                self.eval_venv.close()
                if self._pool is not None:
                    self._pool.shutdown(wait=True, cancel_futures=True)
            from teachbot.report import write_run_report

            for run in self.runs:
                write_run_report(run.path)
        except BaseException:  # failed: every seed's run lock is released now, not at process exit
            for run in self.runs:
                with contextlib.suppress(OSError):  # (a full disk: the first error is the one to tell)
                    run.close()
            raise
        for run in self.runs:  # finished: TensorBoard's files recorded, the locks released
            run.close()
        return loop.last_eval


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
    run_overrides = dict(overrides or {})
    if "seed" in run_overrides or "trainer.seed" in run_overrides:
        given = run_overrides.get("seed", run_overrides.get("trainer.seed"))
        raise ConfigError(f"train_seeds: seed={given!r} in overrides; pass seeds=")
    seeds = [int(s) for s in seeds]
    vec = VecTrainer(env, "ddpg", out, seeds, run_overrides, seed_threads=seed_threads)
    figures = vec.train()
    return [
        SeedRun(s, vec.agents[k], vec.runs[k].checkpoint_path, vec.runs[k].path, figures[k])
        for k, s in enumerate(seeds)
    ]
