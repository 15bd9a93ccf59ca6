"""The one episode loop: ``rollout(env, policy, ...)`` with callbacks (SB3 / LeRobot style).

Every place that steps an env with a policy goes through :func:`rollout`: the trainer
(:mod:`teachbot.train`), evaluation, ``teachbot deploy``, annotation and the experiments. What
differs between them (storing transitions, gradient updates, logging, writing a dataset, stopping
on a signal) lives in :class:`Callback` objects::

    class Log(Callback):
        def on_step(self, step: Step) -> None: print(step.t, step.reward)
        def on_episode_end(self, ep: EpisodeEnd) -> None: print(ep.episode, ep.ret)

    rollout(env, agent, n_episodes=10, seed=0, stream=1, callbacks=[Log()])

Per episode the loop: calls ``policy.reset()`` (an agent clears its per-episode state, e.g. PETS'
warm-start plan), resets the env with ``seed = episode_seed(seed, episode, stream)`` (or the
given ``seeds``), calls ``on_episode_start``, then per step ``policy.act(obs, explore)``,
``env.step``, ``on_step``, and ``should_stop``; at the episode's end (terminated, truncated, the
step budget ``n_steps`` spent, or a callback asked to stop) ``on_episode_end``. An exception inside
an episode (a robot error, Ctrl-C) propagates after ``on_episode_error`` ran, so a callback can
close its log with the reason.

A policy is anything with ``act(obs, explore)`` (an :class:`~teachbot.agents.base.Agent`, the
``IKPolicy``) and optionally ``reset()``, or a plain function ``obs -> action``.

Batched mode: :func:`rollout_batch` runs N envs in lock-step through the same loop (one env is the
case N = 1: :func:`rollout` is ``rollout_batch`` over one slot). Each *slot* k has its own episode
count, reset seeds and step budget; a round resets every slot that still has budget, steps the
running ones together until each has ended (a slot whose episode ended waits for the others), then
closes the round's episodes. The envs are an :class:`EnvSlots` (:class:`VectorEnvSlots` adapts a
vector env such as :class:`~teachbot.envs.arm.vec.ArmReachVec`), the policy a :class:`BatchPolicy`
(one call acts for every running slot, e.g. N seeds' stacked networks). Callbacks see the round's
events together through :meth:`Callback.on_episodes_start`, :meth:`Callback.on_steps` and
:meth:`Callback.on_episodes_end` (by default: the one-episode hooks, slot by slot; ``Step.slot``
and ``EpisodeEnd.slot`` say which env), so work that batches across slots (N seeds' update rounds,
their evaluations) runs once per round. The trainer's callback is the same for one seed and for N
(:class:`teachbot.train.TrainLoop`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


def episode_seed(seed: int, episode: int, stream: int = 0) -> int:
    """A distinct, reproducible reset seed per (run seed, episode, stream)."""
    return int(np.random.SeedSequence([seed, stream, episode]).generate_state(1)[0])


@runtime_checkable
class Policy(Protocol):
    """What :func:`rollout` drives: ``act`` one observation, ``reset`` at each episode start."""

    def act(self, obs: Any, explore: bool) -> Any: ...

    def reset(self) -> None: ...


class FunctionPolicy:
    """A plain ``obs -> action`` function as a :class:`Policy`."""

    def __init__(self, fn: Callable[[Any], Any]):
        self.fn = fn

    def act(self, obs: Any, explore: bool) -> Any:
        return self.fn(obs)

    def reset(self) -> None:
        pass


class _ActOnly:
    """An object with ``act`` but no ``reset`` (nothing to forget between episodes)."""

    def __init__(self, obj: Any):
        self.obj = obj

    def act(self, obs: Any, explore: bool) -> Any:
        return self.obj.act(obs, explore=explore)

    def reset(self) -> None:
        pass


def as_policy(policy: Any) -> Policy:
    """``policy`` as a :class:`Policy` (functions and act-only objects get a no-op ``reset``)."""
    if isinstance(policy, Policy):
        return policy
    if callable(getattr(policy, "act", None)):
        return _ActOnly(policy)
    if callable(policy):
        return FunctionPolicy(policy)
    raise TypeError(f"{policy!r} is not a policy: expected act(obs, explore) or a function obs -> action")


@dataclass
class Step:
    """One transition, as ``on_step`` sees it.

    ``cut``: the episode ends after this step without a terminal state (time limit or the
    rollout's step budget), i.e. a truncation as far as a replay buffer is concerned.
    ``episode`` counts from ``first_episode``; ``t`` is the step inside the episode (0-based);
    ``total`` the steps taken by this rollout so far, this one included.
    """

    obs: Any
    action: Any
    reward: float
    next_obs: Any
    terminated: bool
    truncated: bool
    info: dict[str, Any]
    episode: int
    t: int
    total: int
    cut: bool = False
    slot: int = 0  # the env of a batched rollout (0 for one env)


@dataclass
class EpisodeStart:
    """One episode starting, as ``on_episodes_start`` sees it: after the reset of slot ``slot``."""

    slot: int
    episode: int
    obs: Any
    info: dict[str, Any]


@dataclass
class EpisodeEnd:
    """One finished (or cut short) episode, as ``on_episode_end`` sees it.

    ``done``: it ended by termination or truncation (False: budget spent or stopped mid-way).
    """

    episode: int
    seed: int | None
    ret: float
    length: int
    info: dict[str, Any]
    obs: Any
    done: bool
    stopped: bool
    slot: int = 0  # the env of a batched rollout (0 for one env)


class Callback:
    """Hooks of :func:`rollout`; override the ones you need (all default to doing nothing)."""

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        """After ``env.reset``; ``obs`` is the first observation."""

    def on_step(self, step: Step) -> None:
        """After every ``env.step``."""

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        """After the episode's last step (also when the budget or a stop cut it short)."""

    def on_episode_error(self, episode: int, error: BaseException) -> None:
        """An exception (robot error, Ctrl-C) is leaving the episode; it is re-raised afterwards."""

    def should_stop(self) -> bool:
        """Checked after every step: True ends the rollout (the episode is closed first)."""
        return False

    # -- the same hooks for a round of a batched rollout (one env: lists of one) ------------------
    def on_episodes_start(self, starts: list[EpisodeStart]) -> None:
        """After the round's resets; default: ``on_episode_start`` slot by slot."""
        for start in starts:
            self.on_episode_start(start.episode, start.obs, start.info)

    def on_steps(self, steps: list[Step]) -> None:
        """After every (batched) env step, one :class:`Step` per slot that stepped; default: ``on_step``."""
        for step in steps:
            self.on_step(step)

    def on_episodes_end(self, ends: list[EpisodeEnd]) -> None:
        """After the round's last step, one :class:`EpisodeEnd` per slot; default: ``on_episode_end``."""
        for end in ends:
            self.on_episode_end(end)


@dataclass
class RolloutResult:
    """What a rollout did: per-episode returns, lengths, final infos, seeds and final observations."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    seeds: list[int | None] = field(default_factory=list)
    steps: int = 0
    stopped: bool = False
    final_obs: list[Any] = field(default_factory=list)

    def success(self) -> list[float]:
        """info['is_success'] at each episode's last step (NaN where the env has none)."""
        return [float(i.get("is_success", np.nan)) for i in self.infos]

    def summary(self) -> dict[str, Any]:
        """The evaluation figures: success rate, return mean/std, length, final distances."""
        succ = self.success()
        finals = [float(i.get("distance", np.nan)) for i in self.infos]
        out: dict[str, Any] = {
            "success_rate": float(np.nanmean(succ)) if not np.all(np.isnan(succ)) else float("nan"),
            "return_mean": float(np.mean(self.returns)),
            "return_std": float(np.std(self.returns)),
            "length_mean": float(np.mean(self.lengths)),
            "returns": list(self.returns),
            "successes": succ,
        }
        if not np.all(np.isnan(finals)):
            out["final_distance_mean"] = float(np.nanmean(finals))
            out["final_distance_max"] = float(np.nanmax(finals))
            out["final_distances"] = finals
        return out


class EnvSlots(Protocol):
    """The envs of a batched rollout: ``n`` slots reset and stepped together."""

    n: int

    def reset(
        self, slots: list[int], seeds: list[int | None], options: list[dict[str, Any] | None]
    ) -> list[tuple[Any, dict[str, Any]]]:
        """Reset ``slots`` (the others keep their state): (obs, info) per slot."""
        ...

    def step(
        self, slots: list[int], actions: list[Any]
    ) -> list[tuple[Any, float, bool, bool, dict[str, Any]]]:
        """Step ``slots`` with their ``actions``: (obs, reward, terminated, truncated, info) per slot."""
        ...


class OneEnv:
    """A gymnasium env as the one slot of a batched rollout."""

    n = 1

    def __init__(self, env: Any):
        self.env = env

    def reset(
        self, slots: list[int], seeds: list[int | None], options: list[dict[str, Any] | None]
    ) -> list[tuple[Any, dict[str, Any]]]:
        return [self.env.reset(seed=seeds[0], options=options[0])]

    def step(
        self, slots: list[int], actions: list[Any]
    ) -> list[tuple[Any, float, bool, bool, dict[str, Any]]]:
        return [self.env.step(actions[0])]


def _row(batched: Any, k: int) -> Any:
    """Entry ``k`` of a batched observation (an array, or a dict of arrays)."""
    if isinstance(batched, dict):
        return {key: value[k] for key, value in batched.items()}
    return batched[k]


class VectorEnvSlots:
    """A vector env as rollout slots: ``num_envs`` envs behind one ``reset(seed=[...],
    options={"reset_mask": mask})`` and one ``step(actions)``, observations and infos batched along
    axis 0 (gymnasium's ``VectorEnv`` API with a reset mask, e.g. ArmReachVec).

    Every ``step`` steps all envs: those not running in this step get a zero action (their episode
    has ended; they are reset before they run again). ``obs`` holds the last batched observation
    of all envs (a :class:`BatchPolicy` may act on it as a whole). Per-slot infos leave out
    gymnasium's ``_key`` masks. Per-episode reset options are not supported (the reset mask is the
    only option)."""

    def __init__(self, venv: Any, action_space: Any):
        self.venv, self.n = venv, int(venv.num_envs)
        self.action_space = action_space
        self.obs: Any = None

    @staticmethod
    def _info(info: dict[str, Any], k: int) -> dict[str, Any]:
        return {key: value[k] for key, value in info.items() if not key.startswith("_")}

    def reset(
        self, slots: list[int], seeds: list[int | None], options: list[dict[str, Any] | None]
    ) -> list[tuple[Any, dict[str, Any]]]:
        if any(options):
            raise ValueError(f"VectorEnvSlots: per-episode reset options are not supported ({options})")
        mask = np.zeros(self.n, bool)
        mask[slots] = True
        all_seeds: list[int | None] = [None] * self.n
        for k, seed in zip(slots, seeds):
            all_seeds[k] = seed
        self.obs, info = self.venv.reset(seed=all_seeds, options={"reset_mask": mask})
        return [(_row(self.obs, k), self._info(info, k)) for k in slots]

    def step(
        self, slots: list[int], actions: list[Any]
    ) -> list[tuple[Any, float, bool, bool, dict[str, Any]]]:
        space = self.action_space
        batch = np.zeros((self.n, *space.shape), space.dtype)
        for k, action in zip(slots, actions):
            batch[k] = action
        self.obs, reward, terminated, truncated, info = self.venv.step(batch)
        return [
            (
                _row(self.obs, k),
                float(reward[k]),
                bool(terminated[k]),
                bool(truncated[k]),
                self._info(info, k),
            )
            for k in slots
        ]


class BatchPolicy(Protocol):
    """What :func:`rollout_batch` drives: one action per running slot, ``reset_slot`` at each of a
    slot's episode starts. ``obs[k]`` is slot k's latest observation (None before its first reset)."""

    def act_batch(self, obs: list[Any], slots: list[int], explore: bool) -> list[Any]: ...

    def reset_slot(self, slot: int) -> None: ...


class _OnePolicy:
    """A :class:`Policy` as the :class:`BatchPolicy` of one slot."""

    def __init__(self, policy: Policy):
        self.policy = policy

    def act_batch(self, obs: list[Any], slots: list[int], explore: bool) -> list[Any]:
        return [self.policy.act(obs[0], explore=explore)]

    def reset_slot(self, slot: int) -> None:
        self.policy.reset()


def _check_budget(n_episodes: int | None, n_steps: int | None, seeds: Sequence[Any] | None) -> int | None:
    if n_episodes is None and n_steps is None and seeds is None:
        raise ValueError("rollout needs n_episodes, n_steps or seeds (it would never end)")
    if n_episodes is None and seeds is not None:
        n_episodes = len(seeds)
    if (n_episodes is not None and n_episodes < 0) or (n_steps is not None and n_steps < 0):
        raise ValueError(f"n_episodes={n_episodes}, n_steps={n_steps}: must be >= 0")
    return n_episodes


def rollout(
    env: Any,
    policy: Any,
    *,
    n_episodes: int | None = None,
    n_steps: int | None = None,
    callbacks: Sequence[Callback] = (),
    seed: int | None = None,
    stream: int = 0,
    first_episode: int = 0,
    seeds: Sequence[int | None] | None = None,
    options: dict[str, Any] | Callable[[int], dict[str, Any] | None] | None = None,
    explore: bool = False,
) -> RolloutResult:
    """Run ``policy`` on ``env`` for ``n_episodes`` episodes and/or ``n_steps`` steps in total.

    Reset seeds: ``seeds[i]`` for the i-th episode if given, else ``episode_seed(seed,
    first_episode + i, stream)`` when ``seed`` is set, else None (the env's own stream).
    ``options``: reset options, or a function of the episode number returning them.
    ``explore``: passed to ``policy.act`` (True while training, False to evaluate/deploy).
    """
    return rollout_batch(
        OneEnv(env),
        _OnePolicy(as_policy(policy)),
        n_episodes=[n_episodes],
        n_steps=[n_steps],
        callbacks=callbacks,
        seed=[seed],
        stream=stream,
        first_episode=[first_episode],
        seeds=[seeds],
        options=options,
        explore=explore,
    )[0]


def rollout_batch(
    envs: EnvSlots,
    policy: BatchPolicy,
    *,
    n_episodes: Sequence[int | None] | None = None,
    n_steps: Sequence[int | None] | None = None,
    callbacks: Sequence[Callback] = (),
    seed: Sequence[int | None] | None = None,
    stream: int = 0,
    first_episode: Sequence[int] | None = None,
    seeds: Sequence[Sequence[int | None] | None] | None = None,
    options: dict[str, Any] | Callable[[int], dict[str, Any] | None] | None = None,
    explore: bool = False,
) -> list[RolloutResult]:
    """The loop of :func:`rollout` over the ``envs.n`` slots of ``envs`` at once (module docstring):
    ``n_episodes``, ``n_steps``, ``seed``, ``first_episode`` and ``seeds`` are per slot (lists of
    ``envs.n``), with the meaning :func:`rollout` gives them; one :class:`RolloutResult` per slot.
    A callback's stop ends every slot's episode (each is closed) and the rollout."""
    n = envs.n

    def per_slot(values: Sequence[Any] | None, default: Any, what: str) -> list[Any]:
        out = [default] * n if values is None else list(values)
        if len(out) != n:
            raise ValueError(f"{what}: {len(out)} values for {n} slots")
        return out

    seeds_of = per_slot(seeds, None, "seeds")
    steps_of = per_slot(n_steps, None, "n_steps")
    episodes_of = [
        _check_budget(e, s, sd)
        for e, s, sd in zip(per_slot(n_episodes, None, "n_episodes"), steps_of, seeds_of)
    ]
    seed_of = per_slot(seed, None, "seed")
    first_of = per_slot(first_episode, 0, "first_episode")
    results = [RolloutResult() for _ in range(n)]
    done_episodes = [0] * n
    last_obs: list[Any] = [None] * n
    last_info: list[dict[str, Any]] = [{} for _ in range(n)]

    def wants_more(k: int) -> bool:
        n_ep, n_st = episodes_of[k], steps_of[k]
        return (n_ep is None or done_episodes[k] < n_ep) and (n_st is None or results[k].steps < n_st)

    while True:
        active = [k for k in range(n) if wants_more(k)]
        if not active:
            break
        episode = {k: first_of[k] + done_episodes[k] for k in active}
        reset_seed: dict[int, int | None] = {}
        for k in active:
            if seeds_of[k] is not None:
                reset_seed[k] = seeds_of[k][done_episodes[k]]
            else:
                reset_seed[k] = (
                    episode_seed(seed_of[k], episode[k], stream) if seed_of[k] is not None else None
                )
        reset_options = [options(episode[k]) if callable(options) else options for k in active]
        ret = dict.fromkeys(active, 0.0)
        length = dict.fromkeys(active, 0)
        ended = dict.fromkeys(active, False)
        stop = False
        try:
            for k in active:
                policy.reset_slot(k)
            firsts = envs.reset(active, [reset_seed[k] for k in active], reset_options)
            for k, (obs, info) in zip(active, firsts):
                last_obs[k], last_info[k] = obs, info
            starts = [EpisodeStart(k, episode[k], last_obs[k], last_info[k]) for k in active]
            for cb in callbacks:
                cb.on_episodes_start(starts)
            running = list(active)
            while running:
                actions = policy.act_batch(last_obs, running, explore)
                outcomes = envs.step(running, actions)
                steps, still = [], []
                for k, action, (next_obs, reward, term, trunc, info) in zip(running, actions, outcomes):
                    result = results[k]
                    length[k] += 1
                    result.steps += 1
                    ret[k] += float(reward)
                    ended[k] = bool(term or trunc)
                    budget_out = steps_of[k] is not None and result.steps >= steps_of[k]
                    step = Step(
                        last_obs[k], action, float(reward), next_obs, bool(term), bool(trunc), info,
                        episode[k], length[k] - 1, result.steps, slot=k,
                    )  # fmt: skip
                    step.cut = bool(trunc or budget_out) and not term
                    steps.append(step)
                    last_obs[k], last_info[k] = next_obs, info
                    if not (ended[k] or budget_out):
                        still.append(k)
                for cb in callbacks:
                    cb.on_steps(steps)
                stop = any(cb.should_stop() for cb in callbacks)
                running = [] if stop else still
        except BaseException as e:
            for k in active:
                for cb in callbacks:
                    cb.on_episode_error(episode[k], e)
            raise
        ends = []
        for k in active:
            end = EpisodeEnd(
                episode[k],
                reset_seed[k],
                ret[k],
                length[k],
                last_info[k],
                last_obs[k],
                ended[k],
                stop,
                slot=k,
            )
            result = results[k]
            result.returns.append(ret[k])
            result.lengths.append(length[k])
            result.infos.append(last_info[k])
            result.seeds.append(reset_seed[k])
            result.final_obs.append(last_obs[k])
            done_episodes[k] += 1
            ends.append(end)
        for cb in callbacks:
            cb.on_episodes_end(ends)
        if stop or any(cb.should_stop() for cb in callbacks):
            for result in results:
                result.stopped = True
            break
    return results
