"""``pets-head``: PETS that plans in the proprioceptive state, with a learned state -> goal-space head.

The arm from images: PETS on ``arm-reach-image`` must predict the 9-32 values of an image
embedding from ~1,500 transitions, and its cost is the distance of that *predicted* latent to the
goal image's. On the joint state alone PETS learns the arm well (``arm-reach``, docs/guides/pets.md).
So this agent splits the two:

* the ensemble's state is the ``observation`` only (for the arm: 4 joint angles + 4 velocities,
  the proprioception a real arm has), not the achieved goal;
* a small MLP **head** maps the first ``head_inputs`` observation entries (the arm: the 4 joint
  angles) to the goal space, regressed after every training episode on all the (observation,
  ``achieved_goal``) pairs seen so far (for ``arm-reach-image`` the achieved goal is the embedding
  of the camera frame, so the head learns "what the camera would see" from the joints);
* the planner's per-step cost is ``||head(predicted observation) - desired_goal||`` (+
  ``action_cost ||a||^2``).

Head-ensemble options (the defaults, K = 3 heads of 32 units and beta = 1, won a registered test:
docs/reproduction/teaching-real-robots.md; a single head of 64 units is ``head_ensemble=1
head_beta=0 head_hidden=64``):

* ``head_ensemble`` K >= 2 heads (different seeded inits; heads 2..K each fit on their own
  bootstrap resample of the pairs at every refit): the distance term is the mean over the heads,
  ``mean_k ||h_k(q) - g||``, and ``head_beta`` beta adds ``beta * spread(q)``, where
  ``spread(q) = sqrt(mean_k ||h_k(q) - mean_j h_j(q)||^2)`` is the heads' disagreement in latent
  units (large where no data constrains them: keeps the planner where the head knows);
* ``terminal_weight`` w: the last horizon step's cost counts ``1 + w`` times (a terminal cost
  against attractors the horizon does not see past).

The reward still comes only from the images (the head is fitted to image embeddings; the goal is
the goal image's embedding); no true tool position is used. ``state_frame="arm_yaw"`` here means
the arm's joint 1 angle (observation entry 0) is not an input of the dynamics networks (joint 1 is
a vertical axis: the joints' dynamics do not depend on it; the head still reads it). The
:class:`~teachbot.agents.pets.agent.PETSAgent` code is used unchanged: this subclass replaces only
``state_of`` (the model state), ``_cost`` and the end-of-episode training.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from teachbot.agents.pets.agent import PETSAgent, PETSConfig, is_goal_space
from teachbot.agents.pets.propagation import CostFn
from teachbot.config import check, field
from teachbot.registry import register

#: where the cost's goal-space values come from (:attr:`PETSHeadConfig.head_model`)
HEAD_MODELS = ("learned", "arm-kinematics")


@dataclass(frozen=True)
class PETSHeadConfig(PETSConfig):
    """PETS' fields, plus the head's."""

    head_inputs: int = field(
        0, "leading observation entries the head reads (0: all; the arm: 4 joint angles)"
    )
    head_hidden: int = field(32, "units per hidden layer of each head MLP (tanh)")
    head_layers: int = field(2, "hidden layers of the head MLP")
    head_lr: float = field(3e-3, "Adam learning rate of the head")
    head_steps: int = field(100, "head gradient steps per refit (after every training episode; warm-started)")
    head_batch: int = field(256, "head minibatch size (all pairs when fewer)")
    head_ensemble: int = field(
        3, "heads K (>= 2: cost uses their mean distance; heads 2..K bootstrapped; 1: a single head)"
    )
    head_beta: float = field(
        1.0, "weight of the heads' disagreement (latent units) in the cost; needs K >= 2 (0: off)"
    )
    terminal_weight: float = field(0.0, "extra weight of the last horizon step's cost (1 + w in all)")
    head_model: str = field(
        "learned",
        "learned: the MLP heads above, regressed on the achieved goals; arm-kinematics: the arm's exact "
        "forward kinematics of the 4 joint angles, for goal spaces computed from the joint readings "
        "(arm-reach-image's pose, 9 values, or tool, 3; no head is fitted)",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.head_model in HEAD_MODELS, "head_model", self.head_model,
              f"must be one of {', '.join(HEAD_MODELS)}")  # fmt: skip
        for name in ("head_hidden", "head_layers", "head_steps", "head_batch", "head_ensemble"):
            check(getattr(self, name) >= 1, name, getattr(self, name), "must be >= 1")
        check(self.head_inputs >= 0, "head_inputs", self.head_inputs, "must be >= 0")
        check(self.head_lr > 0, "head_lr", self.head_lr, "must be > 0")
        check(bool(np.isfinite(self.head_beta)) and self.head_beta >= 0, "head_beta", self.head_beta,
              "must be a finite number >= 0")  # fmt: skip
        check(self.head_beta == 0 or self.head_ensemble >= 2, "head_beta", self.head_beta,
              f"needs head_ensemble >= 2 (got {self.head_ensemble}): one head has no disagreement")  # fmt: skip
        check(bool(np.isfinite(self.terminal_weight)) and self.terminal_weight >= 0, "terminal_weight",
              self.terminal_weight, "must be a finite number >= 0")  # fmt: skip


class GoalHead(nn.Module):
    """MLP from (standardised) observation entries to the goal space; the standardisation is kept."""

    x_mean: torch.Tensor
    x_std: torch.Tensor
    y_mean: torch.Tensor
    y_std: torch.Tensor

    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int, generator: torch.Generator):
        super().__init__()
        dims = [n_in] + [hidden] * layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            mods += [nn.Linear(a, b), nn.Tanh()]
        mods.append(nn.Linear(dims[-1], n_out))
        self.net = nn.Sequential(*mods)
        with torch.no_grad():  # seeded initialisation, independent of torch's global generator
            for m in self.net:
                if isinstance(m, nn.Linear):
                    bound = 1.0 / np.sqrt(m.in_features)
                    m.weight.copy_(torch.rand(m.weight.shape, generator=generator) * 2 * bound - bound)
                    m.bias.zero_()
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("y_mean", torch.zeros(n_out))
        self.register_buffer("y_std", torch.ones(n_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.net((x - self.x_mean) / self.x_std)
        return z * self.y_std + self.y_mean


@register(
    "agent",
    "pets-head",
    description="PETS planning in the observation, cost = ||head(obs) - goal||, head regressed on achieved goals",
)
class PETSHeadAgent(PETSAgent):
    config_cls = PETSHeadConfig

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: PETSHeadConfig | None = None,
        seed: int = 0,
    ):
        config = config or PETSHeadConfig()
        if not is_goal_space(observation_space):
            raise TypeError(f"pets-head needs a Fetch-style dict observation space, got {observation_space}")
        sp = observation_space.spaces  # type: ignore[attr-defined]
        obs_dim = int(np.prod(sp["observation"].shape))
        goal_dim = int(np.prod(sp["achieved_goal"].shape))
        if config.state_frame == "arm_yaw" and obs_dim != 8:
            raise ValueError(
                f"pets-head state_frame='arm_yaw' needs the arm's 8-d observation, got {obs_dim}-d"
            )
        if config.head_inputs > obs_dim:
            raise ValueError(f"head_inputs={config.head_inputs}: the observation has only {obs_dim} entries")
        if config.head_model == "arm-kinematics":
            if goal_dim not in (3, 9) or obs_dim < 4 or config.head_inputs not in (0, 4):
                raise ValueError(
                    f"head_model='arm-kinematics' needs the arm's joint angles first in the observation "
                    f"(head_inputs 0 or 4, got {config.head_inputs}; observation {obs_dim}-d) and a goal space "
                    f"of the tool (3) or the pose (9), got {goal_dim}"
                )
            config = dataclasses.replace(config, head_inputs=4)
        if config.yaw_cost and (goal_dim not in (3, 9) or obs_dim != 8):
            raise ValueError(
                f"pets-head yaw_cost={config.yaw_cost} needs the arm's goal space of the tool (3) or the pose "
                f"(9, the tool last), whose tool position gives the goal's azimuth, and the arm's 8-d "
                f"observation (joint 1 first); got a {goal_dim}-d goal and a {obs_dim}-d observation"
            )
        # the ensemble models the observation alone: build PETS on a dict space with an empty goal
        empty = gym.spaces.Box(-1.0, 1.0, (0,), np.float32)
        model_space = gym.spaces.Dict(
            {"observation": sp["observation"], "achieved_goal": empty, "desired_goal": empty}
        )
        super().__init__(
            model_space, action_space, dataclasses.replace(config, state_frame="raw", yaw_cost=0.0), seed
        )
        self.observation_space = observation_space
        self.config = config  # the frame's dropped input (q1) then applies in dataset() and _fold()
        self.head_in = config.head_inputs or obs_dim
        self.goal_dim = goal_dim
        self.head_gen = torch.Generator().manual_seed(seed + 7_919)
        self.head = GoalHead(
            self.head_in, goal_dim, config.head_hidden, config.head_layers, self.head_gen
        ).to(self.device)
        self.head_optim = torch.optim.Adam(self.head.parameters(), lr=config.head_lr, foreach=True)
        # heads 2..K: their own generator (inits, bootstraps, minibatches), so head 1 and its
        # training are exactly the K = 1 agent's
        self.extra_gen = torch.Generator().manual_seed(seed + 15_485)
        self.extra_heads = nn.ModuleList(
            GoalHead(self.head_in, goal_dim, config.head_hidden, config.head_layers, self.extra_gen)
            for _ in range(config.head_ensemble - 1)
        ).to(self.device)
        self.extra_optims = [
            torch.optim.Adam(h.parameters(), lr=config.head_lr, foreach=True) for h in self.extra_heads
        ]
        self.head_fitted = False

    @property
    def heads(self) -> list[GoalHead]:
        return [self.head, *self.extra_heads]  # type: ignore[list-item]

    def head_outputs(self, q: torch.Tensor) -> torch.Tensor:
        """(K, ..., goal) predictions of every head for head inputs ``q`` (..., head_in)."""
        return torch.stack([h(q) for h in self.heads])

    def head_disagreement(self, q: torch.Tensor) -> torch.Tensor:
        """sqrt(mean_k ||h_k(q) - mean_j h_j(q)||^2): the heads' spread in latent units (0 for K = 1)."""
        out = self.head_outputs(q)
        return ((out - out.mean(0)) ** 2).sum(-1).mean(0).sqrt()

    # -- model state and cost --------------------------------------------------------------------
    def state_of(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs["observation"], np.float32)
        return o.reshape(*(o.shape[:-1] if o.ndim > 1 else ()), -1)

    def kinematic_goal(self, q: torch.Tensor) -> torch.Tensor:
        """``head_model='arm-kinematics'``: the goal-space values of joint angles q (..., 4): joint 3,
        joint 4 and the tool (9, the pose) or the tool alone (3), as the env computes them."""
        from teachbot.robots.arm.kinematics import fk_points_torch

        points = fk_points_torch(q)
        if self.goal_dim == 3:
            return points[..., 3, :]
        return points[..., 1:, :].reshape(*q.shape[:-1], 9)

    def yaw_term(self, goal: torch.Tensor) -> Any:
        """``yaw_cost`` w > 0: states (..., 8) -> ``w * rho_g * max(0, |q1 - phi_g| - YAW_SLACK)``, the
        base-facing term of :meth:`PETSAgent._frame_cost` with (rho_g, phi_g) the horizontal distance
        and azimuth of the goal's tool (the goal's last 3 values); None when w = 0. A goal turned far
        about joint 1 from the arm's start is otherwise a local minimum of the summed distance:
        folding the arm in towards the base lowers the distance at once, turning the base only
        slowly at first."""
        from teachbot.agents.pets.agent import base_facing_term

        return base_facing_term(self.config.yaw_cost, goal[-3:])

    def _cost(self, obs: Any) -> CostFn | None:
        if self._cost_fn is not None:
            return self._cost_fn
        goal = torch.as_tensor(np.asarray(obs["desired_goal"], np.float32).reshape(-1)).to(self.device)
        base = self._goal_cost(goal)
        yaw = self.yaw_term(goal)
        if yaw is None:
            return base

        def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            return base(states, actions) + yaw(states)

        return cost

    def _goal_cost(self, goal: torch.Tensor) -> CostFn:
        """The goal-space cost (learned heads or the arm's kinematics), before the yaw term."""
        if self.config.head_model == "arm-kinematics":
            return self._kinematic_cost(goal)
        head, k, w = self.head, self.head_in, self.config.action_cost
        K, beta, wt, H = (
            self.config.head_ensemble,
            self.config.head_beta,
            self.config.terminal_weight,
            self.config.horizon,
        )

        def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            c = torch.linalg.vector_norm(head(states[..., :k]) - goal, dim=-1)
            return c + w * (actions**2).sum(-1) if w else c

        if K == 1 and wt == 0:
            return cost  # the single-head cost, unchanged

        calls = [0]  # the evaluator calls the cost once per horizon step, t = 0..H-1, in order
        if K > 1:  # all heads in one batched pass: weights stacked (K, in, out); one standardisation
            lins = [[m for m in h.net if isinstance(m, nn.Linear)] for h in self.heads]
            Ws = [torch.stack([hl[i].weight.T for hl in lins]).detach() for i in range(len(lins[0]))]
            bs = [torch.stack([hl[i].bias for hl in lins])[:, None].detach() for i in range(len(lins[0]))]
            xm, xs, ym, ys = head.x_mean, head.x_std, head.y_mean, head.y_std

        def ensemble_cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            q = states[..., :k]
            if K == 1:
                c = torch.linalg.vector_norm(head(q) - goal, dim=-1)
            else:
                z = ((q - xm) / xs).reshape(1, -1, k).expand(K, -1, k)
                for i, (W, b) in enumerate(zip(Ws, bs, strict=True)):
                    z = torch.baddbmm(b, z, W)
                    if i < len(Ws) - 1:
                        z = torch.tanh(z)
                out = (z * ys + ym).reshape(K, *q.shape[:-1], -1)
                c = torch.linalg.vector_norm(out - goal, dim=-1).mean(0)
                if beta:
                    c = c + beta * ((out - out.mean(0)) ** 2).sum(-1).mean(0).sqrt()
            if wt:
                calls[0] += 1
                if calls[0] % H == 0:  # the last step of this evaluation's horizon
                    c = c * (1.0 + wt)
            return c + w * (actions**2).sum(-1) if w else c

        return ensemble_cost

    def _kinematic_cost(self, goal: torch.Tensor) -> CostFn:
        """||FK(q) - goal|| (+ the terminal weight and the action cost): the exact goal-space distance
        for goal spaces computed from the joint readings (the pose's 9 values, or the tool's 3)."""
        w, wt, H = self.config.action_cost, self.config.terminal_weight, self.config.horizon
        calls = [0]

        def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            c = torch.linalg.vector_norm(self.kinematic_goal(states[..., :4]) - goal, dim=-1)
            if wt:
                calls[0] += 1
                if calls[0] % H == 0:
                    c = c * (1.0 + wt)
            return c + w * (actions**2).sum(-1) if w else c

        return cost

    # -- learning ----------------------------------------------------------------------------------
    def head_pairs(self, buffer: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """(head inputs, achieved goals) of every observation in the buffer (obs and next_obs)."""
        b = buffer.gather(np.arange(len(buffer)))
        xs, ys = [], []
        for o in (b.obs, b.next_obs):
            ob = np.asarray(o["observation"], np.float32)
            xs.append(ob.reshape(len(ob), -1)[:, : self.head_in])
            g = np.asarray(o["achieved_goal"], np.float32)
            ys.append(g.reshape(len(g), -1))
        return (torch.as_tensor(np.concatenate(xs)).to(self.device),
                torch.as_tensor(np.concatenate(ys)).to(self.device))  # fmt: skip

    def fit_head(self, x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
        """Refit the head (warm-started) on all pairs; returns its final training MSE."""
        c, h = self.config, self.head
        t0 = time.process_time()
        with torch.no_grad():
            h.x_mean.copy_(x.mean(0))
            h.x_std.copy_(x.std(0).clamp_min(1e-3) if len(x) > 1 else torch.ones_like(h.x_std))
            h.y_mean.copy_(y.mean(0))
            h.y_std.copy_(y.std(0).clamp_min(1e-3) if len(y) > 1 else torch.ones_like(h.y_std))
        n = len(x)
        for _ in range(c.head_steps):
            if n > c.head_batch:
                idx = torch.randint(0, n, (c.head_batch,), generator=self.head_gen).to(self.device)
                xb, yb = x[idx], y[idx]
            else:
                xb, yb = x, y
            loss = (((h(xb) - yb) / h.y_std) ** 2).mean()
            self.head_optim.zero_grad()
            loss.backward()
            self.head_optim.step()
        for e, opt in zip(self.extra_heads, self.extra_optims, strict=True):
            for name in ("x_mean", "x_std", "y_mean", "y_std"):  # the same standardisation
                getattr(e, name).copy_(getattr(h, name))
            boot = torch.randint(0, n, (n,), generator=self.extra_gen).to(self.device)  # its bootstrap
            for _ in range(c.head_steps):
                sub = boot[torch.randint(0, n, (c.head_batch,), generator=self.extra_gen).to(self.device)] \
                    if n > c.head_batch else boot  # fmt: skip
                loss = (((e(x[sub]) - y[sub]) / e.y_std) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        self.head_fitted = True
        with torch.no_grad():
            mse = float((((h(x) - y) / h.y_std) ** 2).mean())
            out = {"head_mse": mse}
            if self.extra_heads:
                out["head_spread"] = float(self.head_disagreement(x).mean())
        return {**out, "head_cpu_s": time.process_time() - t0}

    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        stats = super().on_episode_end(buffer)
        if stats and self.config.head_model == "learned":  # the model was retrained: refit the head
            stats = {**stats, **self.fit_head(*self.head_pairs(buffer))}
        return stats

    # -- persistence -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        s = super().state_dict()
        s["config"] = dataclasses.asdict(self.config)
        s.update(
            head=dict(self.head.state_dict()),
            head_optim=self.head_optim.state_dict(),
            head_gen=self.head_gen.get_state(),
            head_fitted=self.head_fitted,
        )
        if self.extra_heads:
            s["extra_heads"] = [dict(e.state_dict()) for e in self.extra_heads]
            s["extra_optims"] = [o.state_dict() for o in self.extra_optims]
            s["extra_gen"] = self.extra_gen.get_state()
        return s

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.head.load_state_dict(state["head"])
        self.head_optim.load_state_dict(state["head_optim"])
        self.head_gen.set_state(state["head_gen"])
        self.head_fitted = bool(state["head_fitted"])
        extra = state.get("extra_heads", [])
        if len(extra) != len(self.extra_heads):
            raise ValueError(
                f"head_ensemble={self.config.head_ensemble}: the state holds {len(extra) + 1} head(s)"
            )
        for e, o, se, so in zip(self.extra_heads, self.extra_optims, extra, state.get("extra_optims", []),
                                strict=True):  # fmt: skip
            e.load_state_dict(se)
            o.load_state_dict(so)
        if extra:
            self.extra_gen.set_state(state["extra_gen"])
