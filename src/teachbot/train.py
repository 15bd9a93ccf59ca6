"""The trainer: owns collect / update / evaluate / checkpoint / log (as LeRobot and SB3 do).

Algorithms only implement :class:`~teachbot.agents.base.Agent`; the episodes are run by the one
loop, :func:`teachbot.rollout.rollout`, with the trainer's storing / updating / logging /
evaluating / checkpointing as its callbacks. The replay sampler is the agent's choice
(:meth:`~teachbot.agents.base.Agent.make_sampler`, given the user's ``her_strategy`` / ``her_k``). A run is fully described by its
``config.json`` (env name + kwargs, agent name + overrides, :class:`TrainConfig`), so ``--resume``
rebuilds it and continues from the last checkpoint: same step count, same replay buffer, metrics
truncated to the checkpoint so no row is duplicated or missing.

Checkpoints are written only at episode ends, atomically (temp file + rename); a ``kill -9`` at any
moment leaves the previous checkpoint loadable.
"""

from __future__ import annotations

import dataclasses
import inspect
import platform
import signal
import threading
import time
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from teachbot.agents.base import Agent, build_agent  # noqa: F401 - Agent: re-exported for type hints
from teachbot.buffers import ReplayBuffer, ReplayRequest, Sampler
from teachbot.config import ConfigError, check, coerce, field, override
from teachbot.io import atomic_save_torch, load_torch
from teachbot.registry import get, has, make_env
from teachbot.rollout import Callback, EpisodeEnd, Step, episode_seed, rollout
from teachbot.rundir import RunDir, check_resumable


class TrainingInterrupted(KeyboardInterrupt):
    """A first Ctrl-C stopped training cleanly; ``checkpoint`` is the file it wrote (None if none).

    A plain KeyboardInterrupt from ``train`` means it stopped at once (a second Ctrl-C, or one
    before the trainer's handler was installed): no checkpoint was written at that point.
    """

    def __init__(self, checkpoint: Path | None):
        super().__init__(str(checkpoint) if checkpoint else "")
        self.checkpoint = checkpoint


@dataclass(frozen=True)
class TrainConfig:
    steps: int = field(20_000, "total environment steps")
    seed: int = field(0, "seed of every random source (env resets, agent, sampler)")
    batch_size: int = field(256, "transitions per gradient step")
    buffer_size: int = field(1_000_000, "replay buffer capacity (transitions)")
    learning_starts: int = field(1_000, "env steps of uniform random actions before learning")
    update_schedule: Literal["step", "episode"] = field(
        "step", "run update rounds every N steps or every N episodes"
    )
    train_every: int = field(1, "N: steps (or episodes) between update rounds")
    gradient_steps: int = field(1, "gradient steps per update round")
    eval_every: int = field(2_000, "env steps between evaluations (0: only at the end)")
    eval_episodes: int = field(10, "episodes per evaluation, without exploration noise")
    checkpoint_every: int = field(2_000, "env steps between checkpoints (at the next episode end)")
    her_strategy: Literal["none", "future", "final", "episode", "random"] = field(
        "none",
        "HER goal relabelling asked of the agent's replay (make_sampler); agents that own their replay refuse it",
    )
    her_k: int = field(4, "HER: relabelled goals per real goal (ratio k/(k+1))")
    save_buffer: bool = field(True, "save the replay buffer with each checkpoint (needed by --resume)")
    progress: bool = field(True, "show a progress bar")
    eval_videos: int = field(
        0, "evaluation episodes rendered to mp4 + filmstrip (videos/) and TensorBoard at each evaluation"
    )

    def __post_init__(self) -> None:
        check(self.steps > 0, "steps", self.steps, "must be > 0")
        check(self.batch_size > 0, "batch_size", self.batch_size, "must be > 0")
        check(self.buffer_size > 0, "buffer_size", self.buffer_size, "must be > 0")
        check(self.learning_starts >= 0, "learning_starts", self.learning_starts, "must be >= 0")
        check(self.train_every > 0, "train_every", self.train_every, "must be > 0")
        check(self.gradient_steps >= 0, "gradient_steps", self.gradient_steps, "must be >= 0")
        check(self.eval_every >= 0, "eval_every", self.eval_every, "must be >= 0")
        check(self.eval_episodes > 0, "eval_episodes", self.eval_episodes, "must be > 0")
        check(self.checkpoint_every > 0, "checkpoint_every", self.checkpoint_every, "must be > 0")
        check(self.her_k >= 0, "her_k", self.her_k, "must be >= 0")
        check(self.eval_videos >= 0, "eval_videos", self.eval_videos, "must be >= 0")


__all__ = ["TrainConfig", "Trainer", "episode_seed", "evaluate", "coerce_env_kwargs", "split_sections"]


def coerce_env_kwargs(env_name: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """Convert ``--set env.key=value`` strings using the env factory's annotations."""
    if not has("env", env_name):
        return kwargs  # a gymnasium id: pass through
    fac = get("env", env_name).factory
    sig = inspect.signature(fac)
    try:
        hints = typing.get_type_hints(fac)
    except Exception:
        hints = {}
    out = {}
    accepts_var = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    for k, v in kwargs.items():
        if k not in sig.parameters and not accepts_var:
            raise ConfigError(
                f"unknown config key 'env.{k}' for env {env_name!r}; known: "
                f"{', '.join(p for p in sig.parameters if p not in ('robot',))}"
            )
        out[k] = coerce(f"env.{k}", v, hints[k]) if (k in hints and isinstance(v, str)) else v
    return out


def split_sections(values: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Split flat ``{"agent.lr": .., "env.x": .., "steps": ..}`` into (trainer, agent, env)."""
    tr: dict[str, Any] = {}
    ag: dict[str, Any] = {}
    en: dict[str, Any] = {}
    for k, v in values.items():
        if isinstance(v, dict) and k in ("agent", "env", "trainer"):
            {"agent": ag, "env": en, "trainer": tr}[k].update(v)
        elif k.startswith("agent."):
            ag[k[6:]] = v
        elif k.startswith("env."):
            en[k[4:]] = v
        else:
            tr[k.removeprefix("trainer.")] = v
    return tr, ag, en


def evaluate(
    env: gym.Env, agent: Any, episodes: int, seed: int, callbacks: typing.Sequence[Callback] = ()
) -> dict[str, Any]:
    """Run ``episodes`` noise-free episodes (reset seeds ``episode_seed(seed, i, stream=1)``);
    success = info['is_success'] at the last step. The agent's ``reset()`` runs at each start."""
    res = rollout(env, agent, n_episodes=episodes, seed=seed, stream=1, explore=False, callbacks=callbacks)
    return res.summary()


class _BehaviourPolicy:
    """What the trainer acts with: uniform random for ``learning_starts`` steps when the agent
    warms up (:meth:`Agent.uses_random_warmup`), else ``agent.act(obs, explore=True)``."""

    def __init__(self, trainer: Trainer):
        self.t = trainer

    def reset(self) -> None:
        self.t.agent.reset()

    def act(self, obs: Any, explore: bool) -> Any:
        t = self.t
        if t.step < t.cfg.learning_starts and t.agent.uses_random_warmup():
            sp = t.env.action_space
            if isinstance(sp, gym.spaces.Discrete):
                return np.asarray(t.rng.integers(sp.n) + sp.start)
            return t.rng.uniform(sp.low, sp.high).astype(sp.dtype)
        return t.agent.act(obs, explore=explore)


class _TrainCallback(Callback):
    """The trainer's part of the loop: store, update, log, evaluate, checkpoint, honour a stop."""

    def __init__(self, trainer: Trainer, tb: Any, bar: Any):
        self.t, self.tb, self.bar = trainer, tb, bar
        self.logs: dict[str, list[float]] = {}
        self.recent_ret: list[float] = []
        self.recent_succ: list[float] = []
        self.last_eval: dict[str, Any] = {}
        self.t0, self.s0 = time.perf_counter(), trainer.step

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        self.logs = {}

    def on_step(self, s: Step) -> None:
        t = self.t
        t.step += 1
        t.buffer.add(s.obs, s.action, s.reward, s.next_obs, s.terminated, s.cut)
        if t.cfg.update_schedule == "step" and t.step % t.cfg.train_every == 0:
            t._update_round(self.logs)
        self.bar.update(1)

    def should_stop(self) -> bool:
        return self.t._stop

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        t, cfg, logs, info = self.t, self.t.cfg, self.logs, ep.info
        if not ep.done:
            t.buffer.end_episode()
        t.episode += 1
        for k, v in t.agent.on_episode_end(t.buffer).items():
            logs.setdefault(k, []).append(float(v))
        if cfg.update_schedule == "episode" and t.episode % cfg.train_every == 0:
            t._update_round(logs)
        succ = float(info.get("is_success", np.nan))
        self.recent_ret = (self.recent_ret + [ep.ret])[-20:]
        self.recent_succ = (self.recent_succ + [succ])[-20:]
        row = {
            "step": t.step,
            "episode": t.episode,
            "return": ep.ret,
            "length": ep.length,
            "success": succ,
            "updates": t.updates,
            **{k: float(np.mean(v)) for k, v in logs.items()},
        }
        if info.get("lockdown"):
            row["lockdown"] = 1.0
        if not ep.done and t._stop:
            row["interrupted"] = 1.0
        t.run.csv("episodes").append(row)
        for k, v in row.items():
            if k != "step" and isinstance(v, float):
                self.tb.add_scalar(f"train/{k}", v, t.step)
        if t.step >= t.next_eval or t.step >= cfg.steps:
            self.last_eval = t.run_eval(self.tb)
            while t.next_eval <= t.step:
                t.next_eval += cfg.eval_every or cfg.steps
        if t.step >= t.next_ckpt or t.step >= cfg.steps or t._stop:
            t.save_checkpoint()
            while t.next_ckpt <= t.step:
                t.next_ckpt += cfg.checkpoint_every
        sps = (t.step - self.s0) / max(time.perf_counter() - self.t0, 1e-9)
        rs = self.recent_succ
        self.bar.set_postfix(
            ep=t.episode,
            ret=f"{np.mean(self.recent_ret):.2f}",
            succ=f"{np.nanmean(rs):.2f}" if not np.all(np.isnan(rs)) else "-",
            eval=f"{self.last_eval.get('success_rate', float('nan')):.2f}",
            sps=f"{sps:.0f}",
        )


class Trainer:
    """Builds env, eval env, agent, buffer and sampler from names + overrides, then trains."""

    def __init__(
        self,
        env: str,
        agent: str,
        out: str | Path,
        overrides: dict[str, Any] | None = None,
        env_kwargs: dict[str, Any] | None = None,
    ):
        tr, ag, en = split_sections(overrides or {})
        en = {**(env_kwargs or {}), **en}
        # an agent may ask for its own trainer defaults (e.g. the paper's batch size, no random warm-up);
        # the user's values win
        agent_cls: Any = get("agent", agent).factory  # an Agent subclass: trainer_defaults is declared
        tr = {**agent_cls.trainer_defaults, **tr}
        self.cfg: TrainConfig = override(TrainConfig(), tr)
        self.env_name, self.agent_name = env, agent
        self.env_kwargs = coerce_env_kwargs(env, en)
        self.agent_overrides = ag
        self.run = RunDir(out)
        self.env = make_env(env, **self.env_kwargs)
        self.eval_env = make_env(env, **self.env_kwargs)
        self.agent = build_agent(agent, self.env.observation_space, self.env.action_space, ag, self.cfg.seed)
        self.buffer = ReplayBuffer(self.cfg.buffer_size, self.env.observation_space, self.env.action_space)
        self.rng = np.random.default_rng(np.random.SeedSequence([self.cfg.seed, 7]))
        self.sampler = self._make_sampler()
        self.step = self.episode = self.updates = 0
        self.next_eval = self.cfg.eval_every or self.cfg.steps
        self.next_ckpt = self.cfg.checkpoint_every
        self._stop = False
        self._interrupted = False

    @classmethod
    def resume(cls, out: str | Path, steps: int | None = None) -> Trainer:
        c = check_resumable(out)  # config, checkpoint and buffer readable, or one clear RunDirError
        run = RunDir(out, create=False)
        ov = {**c["trainer"], **{f"agent.{k}": v for k, v in c["agent_overrides"].items()}}
        if steps is not None:
            ov["steps"] = steps
        t = cls(c["env"], c["agent"], out, ov, c["env_kwargs"])
        if run.checkpoint_path.is_file():
            t.load_checkpoint()
        return t

    def _make_sampler(self) -> Sampler:
        """The agent's replay choice for the user's request (uniform, HER, or its own)."""
        return self.agent.make_sampler(self.env, ReplayRequest(self.cfg.her_strategy, self.cfg.her_k))

    # -- persistence ---------------------------------------------------------------------------
    def config_dict(self) -> dict[str, Any]:
        import torch

        return {
            "env": self.env_name,
            "agent": self.agent_name,
            "env_kwargs": self.env_kwargs,
            "agent_overrides": self.agent_overrides,
            "trainer": dataclasses.asdict(self.cfg),
            "agent_config": dataclasses.asdict(self.agent.config)  # type: ignore[arg-type]
            if dataclasses.is_dataclass(self.agent.config)
            else {},
            "versions": {
                "python": platform.python_version(),
                "torch": torch.__version__,
                "numpy": np.__version__,
                "gymnasium": gym.__version__,
            },
        }

    def save_checkpoint(self) -> None:
        import torch

        if self.cfg.save_buffer:
            self.buffer.save(self.run.buffer_path)  # buffer first: a checkpoint never points past it
        atomic_save_torch(
            self.run.checkpoint_path,
            {
                "agent": self.agent.state_dict(),
                "trainer": {
                    "step": self.step,
                    "episode": self.episode,
                    "updates": self.updates,
                    "next_eval": self.next_eval,
                    "next_ckpt": self.next_ckpt,
                    "rng": self.rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(),
                },
                "meta": {"env": self.env_name, "agent": self.agent_name, "format": 1},
            },
        )

    def load_checkpoint(self) -> None:
        import torch

        ck = load_torch(self.run.checkpoint_path)
        self.agent.load_state_dict(ck["agent"])
        tr = ck["trainer"]
        self.step, self.episode, self.updates = tr["step"], tr["episode"], tr["updates"]
        self.next_eval, self.next_ckpt = tr["next_eval"], tr["next_ckpt"]
        self.rng.bit_generator.state = tr["rng"]
        torch.set_rng_state(tr["torch_rng"])
        if self.cfg.save_buffer and self.run.buffer_path.is_file():
            self.buffer.load(self.run.buffer_path)
        for name in ("episodes", "eval"):
            self.run.csv(name).truncate_after(self.step)

    # -- the loop ------------------------------------------------------------------------------
    def _update_round(self, logs: dict[str, list[float]]) -> None:
        if not self.agent.wants_updates or self.step < self.cfg.learning_starts or len(self.buffer) == 0:
            return
        for _ in range(self.cfg.gradient_steps):
            batch = self.sampler.sample(self.buffer, self.cfg.batch_size, self.rng)
            for k, v in self.agent.update(batch).items():
                logs.setdefault(k, []).append(float(v))
            self.updates += 1

    def run_eval(self, tb: Any) -> dict[str, Any]:
        from teachbot.interrupt import EpisodeBar, StopWhen

        # a signal during a long evaluation (PETS: minutes) stops it too; its partial figures are not logged
        bar = EpisodeBar(self.cfg.eval_episodes, "evaluating", disable=not self.cfg.progress, leave=False)
        cbs = [bar, StopWhen(lambda: self._stop)]
        try:
            res = evaluate(self.eval_env, self.agent, self.cfg.eval_episodes, self.cfg.seed, callbacks=cbs)
        finally:
            bar.close()
        if self._stop:
            return {**res, "interrupted_eval": True}
        if self.cfg.eval_videos > 0:
            from teachbot.video import log_eval_videos

            res["videos"] = log_eval_videos(self, tb)
        row = {
            "step": self.step,
            "episode": self.episode,
            "updates": self.updates,
            **{k: v for k, v in res.items() if not isinstance(v, list)},
        }
        self.run.csv("eval").append(row)
        for k, v in row.items():
            if k not in ("step",) and isinstance(v, float):
                tb.add_scalar(f"eval/{k}", v, self.step)
        return res

    def train(self) -> dict[str, Any]:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg = self.cfg
        self.run.write_config(self.config_dict())
        tb = SummaryWriter(str(self.run.tb), purge_step=self.step if self.step else None)
        # SIGTERM and a first Ctrl-C finish the present step, log the cut episode, checkpoint, then stop.
        main = threading.current_thread() is threading.main_thread()  # signals only work there
        old = signal.signal(signal.SIGTERM, self._on_sigterm) if main else None
        old_int = signal.signal(signal.SIGINT, self._on_sigint) if main else None
        bar = tqdm(
            total=cfg.steps,
            initial=self.step,
            disable=not cfg.progress,
            unit="step",
            dynamic_ncols=True,
            mininterval=0.5,
        )
        loop = _TrainCallback(self, tb, bar)
        try:
            rollout(
                self.env,
                _BehaviourPolicy(self),
                n_steps=cfg.steps - self.step,
                seed=cfg.seed,
                stream=0,
                first_episode=self.episode,
                explore=True,
                callbacks=[loop],
            )
        except KeyboardInterrupt:  # a second Ctrl-C: stop now, keep the last consistent checkpoint
            raise
        finally:
            bar.close()
            tb.close()
            if main:
                signal.signal(signal.SIGTERM, old)
                signal.signal(signal.SIGINT, old_int)
            self.env.close()
        from teachbot.report import write_run_report

        write_run_report(self.run.path)
        if self._interrupted:
            ck = self.run.checkpoint_path
            raise TrainingInterrupted(ck if ck.is_file() else None)
        return loop.last_eval

    def _on_sigterm(self, *_: Any) -> None:
        self._stop = True  # finish the step, log the episode, checkpoint, exit cleanly

    def _on_sigint(self, *_: Any) -> None:
        self._stop = self._interrupted = True
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C interrupts at once
