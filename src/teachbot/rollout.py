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
            out["final_distances"] = finals
        return out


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
    if n_episodes is None and n_steps is None and seeds is None:
        raise ValueError("rollout needs n_episodes, n_steps or seeds (it would never end)")
    if n_episodes is None and seeds is not None:
        n_episodes = len(seeds)
    if (n_episodes is not None and n_episodes < 0) or (n_steps is not None and n_steps < 0):
        raise ValueError(f"n_episodes={n_episodes}, n_steps={n_steps}: must be >= 0")
    pol = as_policy(policy)
    res = RolloutResult()
    i = 0
    while (n_episodes is None or i < n_episodes) and (n_steps is None or res.steps < n_steps):
        ep = first_episode + i
        if seeds is not None:
            ep_seed = seeds[i]
        else:
            ep_seed = episode_seed(seed, ep, stream) if seed is not None else None
        opts = options(ep) if callable(options) else options
        try:
            pol.reset()
            obs, info = env.reset(seed=ep_seed, options=opts)
            for cb in callbacks:
                cb.on_episode_start(ep, obs, info)
            ret, t, done, stop = 0.0, 0, False, False
            while not done:
                action = pol.act(obs, explore=explore)
                nobs, r, term, trunc, info = env.step(action)
                t += 1
                res.steps += 1
                ret += float(r)
                done = bool(term or trunc)
                budget_out = n_steps is not None and res.steps >= n_steps
                st = Step(obs, action, float(r), nobs, bool(term), bool(trunc), info, ep, t - 1, res.steps)
                st.cut = bool(trunc or budget_out) and not term
                for cb in callbacks:
                    cb.on_step(st)
                obs = nobs
                stop = any(cb.should_stop() for cb in callbacks)
                if budget_out or stop:
                    break
        except BaseException as e:
            for cb in callbacks:
                cb.on_episode_error(ep, e)
            raise
        end = EpisodeEnd(ep, ep_seed, ret, t, info, obs, done, stop)
        res.returns.append(ret)
        res.lengths.append(t)
        res.infos.append(info)
        res.seeds.append(ep_seed)
        res.final_obs.append(obs)
        for cb in callbacks:
            cb.on_episode_end(end)
        i += 1
        if stop or any(cb.should_stop() for cb in callbacks):
            res.stopped = True
            break
    return res
