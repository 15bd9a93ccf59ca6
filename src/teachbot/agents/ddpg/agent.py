"""DDPG (Deep RL for Robotic Manipulation, §2.1.3 Algorithm 1; hyperparameters Table 4.1; networks §4.2 Figs 4.4-4.5).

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

The hot path is :mod:`teachbot.agents.ddpg.fused`: hand-written forward/backward passes on
stacked weights (a single agent is one seed of the stack), buffers allocated once, Adam's fused
kernel and one ``_foreach_lerp_`` for the targets. ``DDPGLosses`` keeps the same maths in autograd
form as the reference the tests check the fused update against. ``device`` (auto|cpu|cuda) picks
where the networks live; checkpoints are CPU tensors and load on either.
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
from teachbot.agents.ddpg.fused import DDPGCore, StackedMLP
from teachbot.agents.ddpg.normalizer import Normalizer, normalize_
from teachbot.buffers import Batch
from teachbot.config import check, field
from teachbot.devices import DeviceError, check_device_spec, resolve_device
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
    device: str = field("auto", "where the networks live: auto (CUDA when present), cpu, cuda, cuda:N")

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
        try:
            check_device_spec(self.device)
        except DeviceError as e:
            check(False, "device", self.device, str(e).split(": ", 1)[1])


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
        self.device = resolve_device(config.device)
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
        self._joint: tuple[np.ndarray, ...] | None = None  # see _joint_stats
        self.d_a = int(np.prod(action_space.shape))
        self.low, self.high = action_space.low.astype(np.float32), action_space.high.astype(np.float32)
        self.center, self.half = (self.high + self.low) / 2, (self.high - self.low) / 2
        self._center_t = torch.from_numpy(self.center.reshape(-1)).to(self.device)
        self._half_t = torch.from_numpy(self.half.reshape(-1)).to(self.device)
        with torch.random.fork_rng():
            torch.manual_seed(seed)  # the same initial weights as nn.Linear's default init gave before
            actor = mlp(d_o + d_g, config.hidden, self.d_a, nn.Tanh())
            critic = mlp(d_o + d_g + self.d_a, config.hidden, 1)
        self._shapes = (actor, critic)  # templates for the nn.Module views below
        self.clip = (-1.0 / (1.0 - config.gamma), 0.0) if config.clip_target else None
        self.core = DDPGCore(
            [actor],
            [critic],
            config.actor_lr,
            config.critic_lr,
            config.gamma,
            config.tau,
            config.action_l2,
            self.clip,
            self.device,
        )
        self.k = 0  # this agent's seed index in ``core`` (see :func:`stack_agents`)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
        self.n_updates = 0

    # -- the networks as nn.Modules (CPU copies of this seed's weights: tests, export, deploy) ----
    def _module(self, net: StackedMLP, template: nn.Sequential) -> nn.Sequential:
        m = copy.deepcopy(template)
        lins = [x for x in m if isinstance(x, nn.Linear)]
        with torch.no_grad():
            for i, lin in enumerate(lins):
                lin.weight.copy_(net.W(i)[self.k])
                lin.bias.copy_(net.b(i)[self.k, 0])
        return m

    def _load_module(self, net: StackedMLP, state: dict[str, Any], template: nn.Sequential) -> None:
        m = copy.deepcopy(template)
        m.load_state_dict(state)
        with torch.no_grad():
            for i, lin in enumerate(x for x in m if isinstance(x, nn.Linear)):
                net.W(i)[self.k].copy_(lin.weight)
                net.b(i)[self.k, 0].copy_(lin.bias)

    @property
    def actor(self) -> nn.Sequential:
        return self._module(self.core.actor, self._shapes[0])

    @property
    def critic(self) -> nn.Sequential:
        return self._module(self.core.critic, self._shapes[1])

    @property
    def actor_t(self) -> nn.Sequential:
        return self._module(self.core.actor_t, self._shapes[0])

    @property
    def critic_t(self) -> nn.Sequential:
        return self._module(self.core.critic_t, self._shapes[1])

    # -- observations ------------------------------------------------------------------------------
    def _split(self, obs: Any) -> tuple[Any, Any]:
        if self.goal_conditioned:
            return obs["observation"], obs["desired_goal"]
        return obs, None

    def preprocess(self, obs: Any) -> torch.Tensor:
        """Batched (B, ...) observations -> normalised network input (B, d_s), on the agent's device."""
        o, g = self._split(obs)
        o = np.asarray(o, np.float32).reshape(len(o), -1)
        if self.g_norm is None:
            x = self.o_norm.numpy(o)
        else:  # one pass over [o, g] with both normalisers' statistics side by side
            x = np.concatenate([o, np.asarray(g, np.float32).reshape(len(o), -1)], 1)
            normalize_(x, *self._joint_stats(), self.o_norm.clip_obs, self.o_norm.clip)
        return torch.from_numpy(x).to(self.device, non_blocking=True)

    def _joint_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """float32 mean and std of ``[observation, desired_goal]`` (kept until a normaliser refreshes:
        each refresh makes new arrays)."""
        o, g = self.o_norm, self.g_norm
        assert g is not None
        c = self._joint
        if (
            c is None
            or c[0] is not o._np_mean
            or c[1] is not g._np_mean
            or c[2] is not o._np_std
            or c[3] is not g._np_std
        ):
            c = self._joint = (
                o._np_mean,
                g._np_mean,
                o._np_std,
                g._np_std,
                np.concatenate([o._np_mean, g._np_mean]),
                np.concatenate([o._np_std, g._np_std]),
            )
        return c[4], c[5]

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
    def batched_obs(self, obs: Any) -> Any:
        o, g = self._split(obs)
        if self.goal_conditioned:
            return {"observation": np.asarray(o)[None], "desired_goal": np.asarray(g)[None]}
        return np.asarray(o)[None]

    def finish_action(self, u: np.ndarray, explore: bool) -> np.ndarray:
        """mu(s) in [-1, 1] (float64, (d_a,)) -> env action: exploration (§4.2) then the action box."""
        if explore:
            u = np.clip(u + self.config.noise_eps * self.rng.standard_normal(self.d_a), -1.0, 1.0)
            if self.rng.random() < self.config.random_eps:
                u = self.rng.uniform(-1.0, 1.0, self.d_a)
        a = self.center + self.half * u
        return a.astype(self.action_space.dtype).reshape(self.action_space.shape)

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        x = self.preprocess(self.batched_obs(obs))[None]  # (S=1, B=1, d_s)
        u = self.core.act(x, self.k, self.k + 1)[0, 0].cpu().numpy().astype(np.float64)
        return self.finish_action(u, explore)

    # -- learning ----------------------------------------------------------------------------------
    def batch_tensors(self, batch: Batch) -> tuple[torch.Tensor, ...]:
        """(x, a, r, x2, done) on the device: normalised states, actions scaled to [-1, 1]."""
        if self.o_norm.count == 0:  # no episode seen yet (e.g. a hand-made batch): use its stats
            self.update_normalizers(batch.obs)
        x, x2 = self.preprocess(batch.obs), self.preprocess(batch.next_obs)
        a = torch.from_numpy(
            (np.asarray(batch.action, np.float32).reshape(len(x), -1) - self.center) / self.half
        ).to(self.device, non_blocking=True)
        r = torch.from_numpy(np.asarray(batch.reward, np.float32)).to(self.device, non_blocking=True)
        done = torch.from_numpy(np.asarray(batch.terminated, np.float32)).to(self.device, non_blocking=True)
        return x, a, r, x2, done

    def update(self, batch: Batch) -> dict[str, float]:
        return self.update_tensors(*self.batch_tensors(batch))

    def update_tensors(
        self, x: torch.Tensor, a: torch.Tensor, r: torch.Tensor, x2: torch.Tensor, done: torch.Tensor
    ) -> dict[str, float]:
        """One gradient step of critic and actor on normalised tensors; soft target update."""
        seed_index = self.k
        out = self.core.update(x[None], a[None], r[None], x2[None], done[None], seed_index, seed_index + 1)
        self.n_updates += 1
        if self.n_updates % self.config.target_update_every == 0:
            self.core.soft_update(seed_index, seed_index + 1)
        critic_loss, actor_loss, q_mean = out[0].tolist()
        return {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": q_mean}

    # -- persistence -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_t.state_dict(),
            "critic_target": self.critic_t.state_dict(),
            "actor_opt": self.core.actor_opt.seed_state(self.k),
            "critic_opt": self.core.critic_opt.seed_state(self.k),
            "o_norm": self.o_norm.state_dict(),
            "g_norm": self.g_norm.state_dict() if self.g_norm else {},
            "rng": self.rng.bit_generator.state,
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        a_tpl, c_tpl = self._shapes
        self._load_module(self.core.actor, state["actor"], a_tpl)
        self._load_module(self.core.critic, state["critic"], c_tpl)
        self._load_module(self.core.actor_t, state["actor_target"], a_tpl)
        self._load_module(self.core.critic_t, state["critic_target"], c_tpl)
        self.core.actor_opt.load_seed_state(self.k, state["actor_opt"])
        self.core.critic_opt.load_seed_state(self.k, state["critic_opt"])
        self.o_norm.load_state_dict(state["o_norm"])
        if self.g_norm is not None:
            self.g_norm.load_state_dict(state["g_norm"])
        self.rng.bit_generator.state = state["rng"]
        self.n_updates = int(state["n_updates"])


def stack_agents(agents: list[DDPGAgent]) -> DDPGCore:
    """One :class:`DDPGCore` holding all ``agents``' networks and Adam states (seed k = agents[k]);
    each agent is re-pointed at its slice, so ``act``/``state_dict`` keep working per seed while
    ``core.update`` steps all seeds at once. The agents must share config and spaces."""
    a0 = agents[0]
    for ag in agents[1:]:
        if ag.config != a0.config or ag.observation_space != a0.observation_space:
            raise ValueError("stack_agents: agents differ in config or observation space")
    core = DDPGCore(
        [ag.actor for ag in agents],
        [ag.critic for ag in agents],
        a0.config.actor_lr,
        a0.config.critic_lr,
        a0.config.gamma,
        a0.config.tau,
        a0.config.action_l2,
        a0.clip,
        a0.device,
    )
    states = [(ag.state_dict(), ag) for ag in agents]
    for k, (st, ag) in enumerate(states):
        ag.core, ag.k = core, k
        ag.load_state_dict(st)
    return core
