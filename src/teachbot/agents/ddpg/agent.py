"""DDPG (seed 001, §2.1.3 Algorithm 1; hyperparameters Table 4.1; networks §4.2 Figs 4.4-4.5).

* actor mu(s|theta_mu): 3 x 256 ReLU, tanh output (scaled to the action box); critic Q(s, a|theta_Q):
  3 x 256 ReLU on [s, a], linear output.
* target nets mu', Q' with soft updates theta' <- tau theta + (1 - tau) theta' (Algorithm 1).
* critic: minimise (1/N) sum_i (y_i - Q(s_i, a_i))^2 with y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}));
  actor: minimise -(1/N) sum_i Q(s_i, mu(s_i)) + lambda mean(mu(s_i)^2) (the "l2 regression"
  lambda = 1 of Table 4.1, OpenAI baselines' ``action_l2`` on the normalised action).
* exploration (§4.2): Gaussian noise eps_n * N(0, 1) added to the action, and with probability eps_r
  a uniformly random action instead.
* goal-conditioned (dict) observations use s = [observation, desired_goal] (the thesis's 11-d state);
  flat Box observations are used as they are. Both are normalised by running mean/std and clipped.

Departures from the thesis text, each as OpenAI baselines' HER code does it (the implementation the
thesis used):

* the target y is clipped to [-1/(1 - gamma), 0] (``clip_target``), valid for sparse rewards in
  [-1, 0] (a return can be neither positive nor below -1/(1-gamma)); turn it off for other rewards;
* tau = 0.05 (baselines' polyak 0.95; Table 4.1 gives no tau);
* actor and critic gradients are both taken on the pre-update critic (one step of each per batch);
* the thesis's figure draws a ReLU on the *input*; that would zero every negative normalised
  feature, so (like baselines) the input is not passed through a ReLU.

The hot path is batched tensors: one numpy -> tensor conversion per batch, ``backward(inputs=...)``
so the actor loss does not compute critic weight gradients, fused Adam, and ``_foreach_lerp_``
for the soft update of all target parameters at once.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from teachbot.agents.base import Agent
from teachbot.agents.ddpg.normalizer import Normalizer
from teachbot.buffers import Batch
from teachbot.config import check, field
from teachbot.registry import register


@dataclass(frozen=True)
class DDPGConfig:
    hidden: tuple[int, ...] = field((256, 256, 256), "hidden layer widths of actor and critic (ReLU)")
    actor_lr: float = field(9e-4, "actor learning rate alpha_a (Table 4.1)")
    critic_lr: float = field(9e-4, "critic learning rate alpha_c (Table 4.1)")
    gamma: float = field(0.98, "discount factor (Table 4.1)")
    tau: float = field(0.05, "soft target update rate (baselines polyak 0.95)")
    action_l2: float = field(1.0, "lambda: L2 penalty on the actor's normalised actions (Table 4.1)")
    noise_eps: float = field(0.2, "eps_n: std of Gaussian action noise, in units of the action half-range")
    random_eps: float = field(0.2, "eps_r: probability of a uniformly random action while exploring")
    clip_target: bool = field(True, "clip critic targets to [-1/(1-gamma), 0] (sparse rewards in [-1, 0])")
    norm_clip: float = field(5.0, "normalised observations are clipped to +-norm_clip")
    norm_eps: float = field(0.01, "lower bound on the normaliser's std")
    clip_obs: float = field(200.0, "raw observations are clipped to +-clip_obs before normalising")
    target_update_every: int = field(1, "gradient steps between soft target updates")
    threads: int = field(1, "torch CPU threads (0: leave torch's setting alone)")

    def __post_init__(self) -> None:
        check(
            len(self.hidden) > 0 and all(h > 0 for h in self.hidden),
            "hidden",
            self.hidden,
            "widths must be > 0",
        )
        check(self.actor_lr > 0, "actor_lr", self.actor_lr, "must be > 0")
        check(self.critic_lr > 0, "critic_lr", self.critic_lr, "must be > 0")
        check(0.0 <= self.gamma < 1.0, "gamma", self.gamma, "must be in [0, 1)")
        check(0.0 < self.tau <= 1.0, "tau", self.tau, "must be in (0, 1]")
        check(self.action_l2 >= 0, "action_l2", self.action_l2, "must be >= 0")
        check(self.noise_eps >= 0, "noise_eps", self.noise_eps, "must be >= 0")
        check(0.0 <= self.random_eps <= 1.0, "random_eps", self.random_eps, "must be in [0, 1]")
        check(self.norm_clip > 0, "norm_clip", self.norm_clip, "must be > 0")
        check(self.norm_eps > 0, "norm_eps", self.norm_eps, "must be > 0")
        check(self.target_update_every > 0, "target_update_every", self.target_update_every, "must be > 0")
        check(self.threads >= 0, "threads", self.threads, "must be >= 0")


def mlp(n_in: int, hidden: tuple[int, ...], n_out: int, out_act: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class DDPGLosses:
    """The update maths of Algorithm 1 (plus the action penalty), on tensors; shapes: x, x2 (B, d_s),
    a (B, d_a) in [-1, 1], r, done (B,)."""

    @staticmethod
    def target(
        critic_t: nn.Module,
        actor_t: nn.Module,
        r: torch.Tensor,
        x2: torch.Tensor,
        done: torch.Tensor,
        gamma: float,
        clip: tuple[float, float] | None,
    ) -> torch.Tensor:
        """y_i = r_i + gamma (1 - done_i) Q'(s_{i+1}, mu'(s_{i+1})), optionally clipped."""
        with torch.no_grad():
            q2 = critic_t(torch.cat([x2, actor_t(x2)], 1)).squeeze(1)
            y = r + gamma * (1.0 - done) * q2
            return y.clamp(clip[0], clip[1]) if clip is not None else y

    @staticmethod
    def critic(
        critic: nn.Module, x: torch.Tensor, a: torch.Tensor, y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        q = critic(torch.cat([x, a], 1)).squeeze(1)
        return (y - q).pow(2).mean(), q

    @staticmethod
    def actor(actor: nn.Module, critic: nn.Module, x: torch.Tensor, action_l2: float) -> torch.Tensor:
        pi = actor(x)
        return -critic(torch.cat([x, pi], 1)).mean() + action_l2 * pi.pow(2).mean()


def soft_update(target: Sequence[torch.Tensor], source: Sequence[torch.Tensor], tau: float) -> None:
    """theta' <- tau theta + (1 - tau) theta' for all parameters in one fused call."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target), list(source), tau)


def _adam(params: Any, lr: float) -> torch.optim.Adam:
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # fused kernels unavailable for this build/device
        return torch.optim.Adam(params, lr=lr, foreach=True)


@register(
    "agent",
    "ddpg",
    description="DDPG (Table 4.1 / Algorithm 1) with obs normalisation; add HER via her_strategy",
)
class DDPGAgent(Agent):
    config_cls = DDPGConfig

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: DDPGConfig | None = None,
        seed: int = 0,
    ):
        config = config or DDPGConfig()
        super().__init__(observation_space, action_space, config, seed)
        if (
            not isinstance(action_space, gym.spaces.Box)
            or not np.isfinite(action_space.low).all()
            or not np.isfinite(action_space.high).all()
        ):
            raise TypeError(f"ddpg needs a bounded Box action space, got {action_space}")
        if config.threads:
            torch.set_num_threads(config.threads)
        self.goal_conditioned = isinstance(observation_space, gym.spaces.Dict)
        if self.goal_conditioned:
            sp = observation_space.spaces  # type: ignore[attr-defined]
            if not {"observation", "desired_goal", "achieved_goal"} <= set(sp):
                raise TypeError(
                    f"ddpg: dict observations must be goal-conditioned (observation, achieved_goal, "
                    f"desired_goal), got keys {sorted(sp)}"
                )
            d_o, d_g = int(np.prod(sp["observation"].shape)), int(np.prod(sp["desired_goal"].shape))
        else:
            d_o, d_g = int(np.prod(observation_space.shape)), 0  # type: ignore[arg-type]
        nc = dict(clip=config.norm_clip, eps=config.norm_eps, clip_obs=config.clip_obs)
        self.o_norm = Normalizer(d_o, **nc)
        self.g_norm = Normalizer(d_g, **nc) if d_g else None
        self.d_a = int(np.prod(action_space.shape))
        self.low, self.high = action_space.low.astype(np.float32), action_space.high.astype(np.float32)
        self.center, self.half = (self.high + self.low) / 2, (self.high - self.low) / 2
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.actor = mlp(d_o + d_g, config.hidden, self.d_a, nn.Tanh())
            self.critic = mlp(d_o + d_g + self.d_a, config.hidden, 1)
        self.actor_t, self.critic_t = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for p in [*self.actor_t.parameters(), *self.critic_t.parameters()]:
            p.requires_grad_(False)
        self._pa, self._pc = list(self.actor.parameters()), list(self.critic.parameters())
        self._targets = [*self.actor_t.parameters(), *self.critic_t.parameters()]
        self._sources = [*self._pa, *self._pc]
        self.actor_opt, self.critic_opt = _adam(self._pa, config.actor_lr), _adam(self._pc, config.critic_lr)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
        self.clip = (-1.0 / (1.0 - config.gamma), 0.0) if config.clip_target else None
        self.n_updates = 0

    # -- observations ------------------------------------------------------------------------------
    def _split(self, obs: Any) -> tuple[Any, Any]:
        if self.goal_conditioned:
            return obs["observation"], obs["desired_goal"]
        return obs, None

    def preprocess(self, obs: Any) -> torch.Tensor:
        """Batched (B, ...) observations -> normalised network input (B, d_s)."""
        o, g = self._split(obs)
        o = torch.as_tensor(np.asarray(o, np.float32)).reshape(len(o), -1)
        x = self.o_norm(o)
        if self.g_norm is not None:
            x = torch.cat([x, self.g_norm(torch.as_tensor(np.asarray(g, np.float32)).reshape(len(g), -1))], 1)
        return x

    def update_normalizers(self, obs: Any, goals: np.ndarray | None = None) -> None:
        """Add observations (and goals: desired and achieved, as HER relabels with both) to the stats."""
        o, g = self._split(obs)
        self.o_norm.update(o)
        if self.g_norm is not None:
            self.g_norm.update(
                g
                if goals is None
                else np.concatenate(
                    [np.asarray(g).reshape(-1, self.g_norm.size), goals.reshape(-1, self.g_norm.size)]
                )
            )

    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        """Update the normalisers with the episode just stored (before the updates that follow it)."""
        if len(buffer) == 0:
            return {}
        last = (buffer.pos - 1) % buffer.capacity
        n = int(buffer.ep_len[last]) or int(buffer.t[last]) + 1
        slots = (last - n + 1 + np.arange(n)) % buffer.capacity
        slots = slots[buffer.episode[slots] == buffer.episode[last]]
        if self.goal_conditioned:
            obs = {k: buffer.obs[k][slots] for k in ("observation", "desired_goal")}
            self.update_normalizers(obs, buffer.next_obs["achieved_goal"][slots])
        else:
            self.update_normalizers(buffer.obs["_"][slots])
        return {}

    # -- acting ------------------------------------------------------------------------------------
    def act(self, obs: Any, explore: bool) -> np.ndarray:
        o, g = self._split(obs)
        batched = (
            {"observation": np.asarray(o)[None], "desired_goal": np.asarray(g)[None]}
            if self.goal_conditioned
            else np.asarray(o)[None]
        )
        with torch.inference_mode():
            u = self.actor(self.preprocess(batched))[0].numpy().astype(np.float64)
        if explore:
            u = np.clip(u + self.config.noise_eps * self.rng.standard_normal(self.d_a), -1.0, 1.0)
            if self.rng.random() < self.config.random_eps:
                u = self.rng.uniform(-1.0, 1.0, self.d_a)
        a = self.center + self.half * u
        return a.astype(self.action_space.dtype).reshape(self.action_space.shape)

    # -- learning ----------------------------------------------------------------------------------
    def update(self, batch: Batch) -> dict[str, float]:
        if self.o_norm.count == 0:  # no episode seen yet (e.g. a hand-made batch): use its stats
            self.update_normalizers(batch.obs)
        x, x2 = self.preprocess(batch.obs), self.preprocess(batch.next_obs)
        a = torch.from_numpy(
            (np.asarray(batch.action, np.float32).reshape(len(x), -1) - self.center) / self.half
        )
        r = torch.from_numpy(np.asarray(batch.reward, np.float32))
        done = torch.from_numpy(np.asarray(batch.terminated, np.float32))
        return self.update_tensors(x, a, r, x2, done)

    def update_tensors(
        self, x: torch.Tensor, a: torch.Tensor, r: torch.Tensor, x2: torch.Tensor, done: torch.Tensor
    ) -> dict[str, float]:
        """One gradient step of critic and actor on normalised tensors; soft target update."""
        cfg = self.config
        y = DDPGLosses.target(self.critic_t, self.actor_t, r, x2, done, cfg.gamma, self.clip)
        critic_loss, q = DDPGLosses.critic(self.critic, x, a, y)
        actor_loss = DDPGLosses.actor(self.actor, self.critic, x, cfg.action_l2)
        self.critic_opt.zero_grad(set_to_none=True)
        self.actor_opt.zero_grad(set_to_none=True)
        critic_loss.backward(inputs=self._pc)
        actor_loss.backward(inputs=self._pa)  # through the pre-update critic; critic grads untouched
        self.critic_opt.step()
        self.actor_opt.step()
        self.n_updates += 1
        if self.n_updates % cfg.target_update_every == 0:
            soft_update(self._targets, self._sources, cfg.tau)
        return {
            "critic_loss": critic_loss.item(),
            "actor_loss": actor_loss.item(),
            "q_mean": q.detach().mean().item(),
        }

    # -- persistence -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_t.state_dict(),
            "critic_target": self.critic_t.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "o_norm": self.o_norm.state_dict(),
            "g_norm": self.g_norm.state_dict() if self.g_norm else {},
            "rng": self.rng.bit_generator.state,
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_t.load_state_dict(state["actor_target"])
        self.critic_t.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.o_norm.load_state_dict(state["o_norm"])
        if self.g_norm is not None:
            self.g_norm.load_state_dict(state["g_norm"])
        self.rng.bit_generator.state = state["rng"]
        self.n_updates = int(state["n_updates"])
