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

import contextlib
import dataclasses
import inspect
import platform
import signal
import threading
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from teachbot.agents.base import Agent, build_agent  # noqa: F401 - Agent: re-exported for type hints
from teachbot.buffers import ReplayBuffer, ReplayRequest, Sampler
from teachbot.config import ConfigError, check, coerce, did_you_mean, field, override
from teachbot.errors import SettingError
from teachbot.io import atomic_save_torch, load_torch
from teachbot.registry import UnknownNameError, get, has, make_env
from teachbot.rollout import Callback, EpisodeEnd, EpisodeStart, Step, episode_seed, rollout
from teachbot.rundir import RunDir, RunDirError, check_resumable, save_snapshot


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
        check(0 < self.steps <= 10**9, "steps", self.steps, "must be in 1..1000000000 (as --steps)")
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


__all__ = [
    "TrainConfig",
    "TrainLoop",
    "Trainer",
    "episode_seed",
    "evaluate",
    "coerce_env_kwargs",
    "split_sections",
]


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
            known = [p for p in sig.parameters if p not in ("robot",)]
            raise ConfigError(
                f"unknown config key 'env.{k}' for env {env_name!r}{did_you_mean(k, known)}; known: "
                f"{', '.join(known)}"
            )
        out[k] = coerce(f"env.{k}", v, hints[k]) if k in hints else v  # TOML values checked too
    return out


def split_sections(values: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Split flat ``{"agent.lr": .., "env.x": .., "steps": ..}`` into (trainer, agent, env)."""
    trainer_values: dict[str, Any] = {}
    agent_values: dict[str, Any] = {}
    env_values: dict[str, Any] = {}
    sections = {"agent": agent_values, "env": env_values, "trainer": trainer_values}
    for key, value in values.items():
        if isinstance(value, dict) and key in sections:
            sections[key].update(value)
        elif key.startswith("agent."):
            agent_values[key[6:]] = value
        elif key.startswith("env."):
            env_values[key[4:]] = value
        else:
            trainer_values[key.removeprefix("trainer.")] = value
    return trainer_values, agent_values, env_values


def evaluate(
    env: gym.Env, agent: Any, episodes: int, seed: int, callbacks: typing.Sequence[Callback] = ()
) -> dict[str, Any]:
    """Run ``episodes`` noise-free episodes (reset seeds ``episode_seed(seed, i, stream=1)``);
    success = info['is_success'] at the last step. The agent's ``reset()`` runs at each start."""
    result = rollout(env, agent, n_episodes=episodes, seed=seed, stream=1, explore=False, callbacks=callbacks)
    return result.summary()


class _BehaviourPolicy:
    """What the trainer acts with: uniform random for ``learning_starts`` steps when the agent
    warms up (:meth:`Agent.uses_random_warmup`), else ``agent.act(obs, explore=True)``."""

    def __init__(self, trainer: Trainer):
        self.trainer = trainer

    def reset(self) -> None:
        self.trainer.agent.reset()

    def act(self, obs: Any, explore: bool) -> Any:
        if self.trainer.warming_up:
            return self.trainer.random_action()
        return self.trainer.agent.act(obs, explore=explore)


class TrainLoop(Callback):
    """The trainer's part of the one loop (:func:`teachbot.rollout.rollout_batch`): store, update,
    log, evaluate, checkpoint, honour a stop, for one trainer or for N seeds' trainers stepped
    together (slot k of the rollout is ``trainers[k]``).

    What batches across seeds is passed in: ``update_round(slots, logs)`` runs the due slots'
    update rounds (one trainer: :meth:`Trainer.update_round`; N seeds: one stacked round),
    ``evaluate(slots)`` evaluates the due slots, records each (:meth:`Trainer.record_eval`) and
    returns their figures (one trainer: :meth:`Trainer.run_eval`; N seeds: one batched
    evaluation). Every seed's sequence of
    store / update / log / evaluate / checkpoint is the same either way. ``writers``: a TensorBoard
    writer per trainer (None: none)."""

    def __init__(
        self,
        trainers: list[Trainer],
        update_round: Callable[[list[int], list[dict[str, list[float]]]], None],
        evaluate: Callable[[list[int]], list[dict[str, Any]]],
        writers: list[Any],
        bar: Any,
    ):
        self.trainers, self.update_round, self.evaluate = trainers, update_round, evaluate
        self.writers, self.bar = writers, bar
        self.logs: list[dict[str, list[float]]] = [{} for _ in trainers]
        self.recent_returns: list[float] = []
        self.recent_successes: list[float] = []
        self.last_eval: list[dict[str, Any]] = [{} for _ in trainers]
        self.started = time.perf_counter()
        self.first_steps = sum(trainer.step for trainer in trainers)

    def on_episodes_start(self, starts: list[EpisodeStart]) -> None:
        for start in starts:
            self.logs[start.slot] = {}

    def on_steps(self, steps: list[Step]) -> None:
        for step in steps:
            self.trainers[step.slot].record_step(step)
        due = [step.slot for step in steps if self.trainers[step.slot].update_due("step")]
        if due:
            self.update_round(due, self.logs)
        self.bar.update(len(steps))

    def should_stop(self) -> bool:
        return any(trainer.stop_requested for trainer in self.trainers)

    def on_episodes_end(self, ends: list[EpisodeEnd]) -> None:
        trainers = self.trainers
        for end in ends:
            trainers[end.slot].finish_episode(end, self.logs[end.slot])
        due = [end.slot for end in ends if trainers[end.slot].update_due("episode")]
        if due:
            self.update_round(due, self.logs)
        for end in ends:
            row = trainers[end.slot].log_episode(end, self.logs[end.slot], self.writers[end.slot])
            self.recent_returns = (self.recent_returns + [end.ret])[-20:]
            self.recent_successes = (self.recent_successes + [row["success"]])[-20:]
        due = [end.slot for end in ends if trainers[end.slot].eval_due()]
        if due:
            for slot, figures in zip(due, self.evaluate(due)):
                self.last_eval[slot] = figures
        for end in ends:
            if trainers[end.slot].checkpoint_due():
                trainers[end.slot].checkpoint()
        self._show_progress()

    def _show_progress(self) -> None:
        steps = sum(trainer.step for trainer in self.trainers) - self.first_steps
        sps = steps / max(time.perf_counter() - self.started, 1e-9)
        successes = self.recent_successes
        self.bar.set_postfix(
            ep=self.trainers[0].episode,
            ret=f"{np.mean(self.recent_returns):.2f}",
            succ=f"{np.nanmean(successes):.2f}" if not np.all(np.isnan(successes)) else "-",
            eval=f"{self.last_eval[0].get('success_rate', float('nan')):.2f}",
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
        *,
        envs: tuple[gym.Env, gym.Env | None] | None = None,
    ):
        """``envs``: (env, eval env) already built for this run, instead of two made from ``env`` and
        its kwargs (N seeds trained together share one env for the spaces and the HER reward, and
        evaluate on their vector env: no eval env)."""
        trainer_values, agent_values, env_values = split_sections(overrides or {})
        env_values = {**(env_kwargs or {}), **env_values}
        # an agent may ask for its own trainer defaults (e.g. the paper's batch size, no random warm-up);
        # the user's values win
        agent_cls: Any = get("agent", agent).factory  # an Agent subclass: trainer_defaults is declared
        trainer_values = {**agent_cls.trainer_defaults, **trainer_values}
        self.cfg: TrainConfig = override(TrainConfig(), trainer_values)
        self.env_name, self.agent_name = env, agent
        self.env_kwargs = coerce_env_kwargs(env, env_values)
        self.agent_overrides = agent_values
        self.run = RunDir(out)
        if envs is None:
            envs = (make_env(env, **self.env_kwargs), make_env(env, **self.env_kwargs))
        self.env, self.eval_env = envs
        observation_space, action_space = self.env.observation_space, self.env.action_space
        self.agent = build_agent(agent, observation_space, action_space, agent_values, self.cfg.seed)
        self.buffer = ReplayBuffer(self.cfg.buffer_size, self.env.observation_space, self.env.action_space)
        self.rng = np.random.default_rng(np.random.SeedSequence([self.cfg.seed, 7]))
        self.sampler = self._make_sampler()
        self.step = self.episode = self.updates = 0
        self.next_eval = self.cfg.eval_every or self.cfg.steps
        self.next_ckpt = self.cfg.checkpoint_every
        self._stop = False
        self._interrupted = False
        self.checkpointed_step = -1  # the step of the newest checkpoint this process wrote

    @classmethod
    def resume(cls, out: str | Path, steps: int | None = None) -> Trainer:
        config = check_resumable(out)  # config, checkpoint and buffer readable, or one clear RunDirError
        run = RunDir(out, create=False)
        agent_keys = {f"agent.{k}": v for k, v in config["agent_overrides"].items()}
        overrides = {**config["trainer"], **agent_keys}
        if steps is not None:
            overrides["steps"] = steps
        try:
            trainer = cls(config["env"], config["agent"], out, overrides, config["env_kwargs"])
        except (
            ConfigError,
            UnknownNameError,
            SettingError,
        ) as e:  # the run's own settings: config.json was edited
            raise RunDirError(
                f"run config {str(Path(out) / 'config.json')!r}: {e} (config.json edited?)"
            ) from None
        if run.checkpoint_path.is_file():
            trainer.load_checkpoint()
        return trainer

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

        state = {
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
        }
        # checkpoint + buffer + log row counts as one snapshot (teachbot.rundir.save_snapshot)
        save_buffer = self.buffer.save if self.cfg.save_buffer else None
        save_snapshot(self.run, self.step, lambda p: atomic_save_torch(p, state), save_buffer)

    def load_checkpoint(self) -> None:
        import torch

        checkpoint = load_torch(self.run.checkpoint_path)
        self.agent.load_state_dict(checkpoint["agent"])
        state = checkpoint["trainer"]
        self.step, self.episode, self.updates = state["step"], state["episode"], state["updates"]
        self.next_eval, self.next_ckpt = state["next_eval"], state["next_ckpt"]
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        if self.cfg.save_buffer and self.run.buffer_path.is_file():
            self.buffer.load(self.run.buffer_path)
        for name in ("episodes", "eval"):
            self.run.csv(name).truncate_after(self.step)

    # -- the steps of the loop (called by TrainLoop, for one seed or for N together) ---------------
    @property
    def stop_requested(self) -> bool:
        """A signal (or :meth:`request_stop`) asked the run to stop after the present step."""
        return self._stop

    def request_stop(self, interrupted: bool = False) -> None:
        """Stop after the present step: the episode is logged, a checkpoint written, ``train`` returns
        (``interrupted``: it then raises :class:`TrainingInterrupted`, as after a first Ctrl-C)."""
        self._stop = True
        self._interrupted = self._interrupted or interrupted

    @property
    def warming_up(self) -> bool:
        """Acting uniformly at random: the first ``learning_starts`` steps of an agent that warms up."""
        return self.step < self.cfg.learning_starts and self.agent.uses_random_warmup()

    def random_action(self) -> Any:
        """A uniform random action of the env's action space, from the trainer's generator."""
        space: Any = self.env.action_space  # a Box or a Discrete
        if isinstance(space, gym.spaces.Discrete):
            return np.asarray(self.rng.integers(space.n) + space.start)
        return self.rng.uniform(space.low, space.high).astype(space.dtype)

    def record_step(self, step: Step) -> None:
        """Count an env step and store its transition."""
        self.step += 1
        self.buffer.add(step.obs, step.action, step.reward, step.next_obs, step.terminated, step.cut)

    def update_due(self, schedule: str) -> bool:
        """Whether an update round is due now, at a step (``"step"``) or an episode end (``"episode"``)."""
        if self.cfg.update_schedule != schedule:
            return False
        count = self.step if schedule == "step" else self.episode
        return count % self.cfg.train_every == 0

    def update_round(self, logs: dict[str, list[float]]) -> None:
        """``gradient_steps`` updates of the agent on sampled batches (once learning has started)."""
        if not self.agent.wants_updates or self.step < self.cfg.learning_starts or len(self.buffer) == 0:
            return
        for _ in range(self.cfg.gradient_steps):
            batch = self.sampler.sample(self.buffer, self.cfg.batch_size, self.rng)
            for name, value in self.agent.update(batch).items():
                logs.setdefault(name, []).append(float(value))
            self.updates += 1

    def finish_episode(self, end: EpisodeEnd, logs: dict[str, list[float]]) -> None:
        """Close the episode in the buffer (when the env did not end it) and let the agent learn from it."""
        if not end.done:
            self.buffer.end_episode()
        self.episode += 1
        for name, value in self.agent.on_episode_end(self.buffer).items():
            logs.setdefault(name, []).append(float(value))

    def log_episode(self, end: EpisodeEnd, logs: dict[str, list[float]], tb: Any) -> dict[str, Any]:
        """Append the episode's row to episodes.csv (and TensorBoard, when ``tb`` is a writer)."""
        row = {
            "step": self.step,
            "episode": self.episode,
            "return": end.ret,
            "length": end.length,
            "success": float(end.info.get("is_success", np.nan)),
            "updates": self.updates,
            **{name: float(np.mean(values)) for name, values in logs.items()},
        }
        if end.info.get("lockdown"):
            row["lockdown"] = 1.0
        if not end.done and self._stop:
            row["interrupted"] = 1.0
        self.run.csv("episodes").append(row)
        if tb is not None:
            for name, value in row.items():
                if name != "step" and isinstance(value, float):
                    tb.add_scalar(f"train/{name}", value, self.step)
        return row

    def eval_due(self) -> bool:
        return self.step >= self.next_eval or self.step >= self.cfg.steps

    def evaluate_policy(self) -> dict[str, Any]:
        """``eval_episodes`` noise-free episodes on the eval env (a stop cuts them short: the figures
        then carry ``interrupted_eval``)."""
        from teachbot.interrupt import EpisodeBar, StopWhen

        # a signal during a long evaluation (PETS: minutes) stops it too; its partial figures are not logged
        bar = EpisodeBar(self.cfg.eval_episodes, "evaluating", disable=not self.cfg.progress, leave=False)
        callbacks = [bar, StopWhen(lambda: self._stop)]
        if self.eval_env is None:
            raise RuntimeError("this trainer has no eval env (its evaluations are run by its caller)")
        try:
            figures = evaluate(self.eval_env, self.agent, self.cfg.eval_episodes, self.cfg.seed, callbacks)
        finally:
            bar.close()
        if self._stop:
            return {**figures, "interrupted_eval": True}
        return figures

    def record_eval(self, figures: dict[str, Any], tb: Any) -> dict[str, Any]:
        """Append an evaluation's row to eval.csv (and TensorBoard; the videos when ``eval_videos``),
        unless a stop cut it short; schedule the next evaluation. Returns the figures."""
        if not figures.get("interrupted_eval"):
            if self.cfg.eval_videos > 0 and self.eval_env is not None:
                from teachbot.video import log_eval_videos

                figures["videos"] = log_eval_videos(self, tb)
            row = {
                "step": self.step,
                "episode": self.episode,
                "updates": self.updates,
                **{name: value for name, value in figures.items() if not isinstance(value, list)},
            }
            self.run.csv("eval").append(row)
            if tb is not None:
                for name, value in row.items():
                    if name != "step" and isinstance(value, float):
                        tb.add_scalar(f"eval/{name}", value, self.step)
        while self.next_eval <= self.step:
            self.next_eval += self.cfg.eval_every or self.cfg.steps
        return figures

    def run_eval(self, tb: Any) -> dict[str, Any]:
        """Evaluate now and record it (:meth:`evaluate_policy` + :meth:`record_eval`)."""
        return self.record_eval(self.evaluate_policy(), tb)

    def checkpoint_due(self) -> bool:
        return self.step >= self.next_ckpt or self.step >= self.cfg.steps or self._stop

    def checkpoint(self) -> None:
        """Save a checkpoint and schedule the next one."""
        self.save_checkpoint()
        self.checkpointed_step = self.step
        while self.next_ckpt <= self.step:
            self.next_ckpt += self.cfg.checkpoint_every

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
        loop = TrainLoop(
            [self],
            update_round=lambda slots, logs: self.update_round(logs[0]),
            evaluate=lambda slots: [self.run_eval(tb)],
            writers=[tb],
            bar=bar,
        )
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
            if self._stop and self.checkpointed_step != self.step:
                # a stop that came between two episodes ends the loop before the next episode's
                # end, where checkpoints are written: the step reached is saved here
                self.checkpoint()
        except BaseException:  # a second Ctrl-C or a failure: keep the last consistent checkpoint
            with contextlib.suppress(OSError):  # (a full disk: the first error is the one to tell)
                self.run.close()  # and release the run's lock now (a caller may go on in this process)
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
        self.run.close()  # TensorBoard's files recorded in the marker; the run's lock released
        if self._interrupted:
            checkpoint = self.run.checkpoint_path
            raise TrainingInterrupted(checkpoint if checkpoint.is_file() else None)
        return loop.last_eval[0]

    def _on_sigterm(self, *_: Any) -> None:
        self.request_stop()  # finish the step, log the episode, checkpoint, exit cleanly

    def _on_sigint(self, *_: Any) -> None:
        self.request_stop(interrupted=True)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C interrupts at once
