"""``pets-head``: PETS that plans in the proprioceptive state, with a learned state -> goal-space head.

Issue 12 (the arm from images): PETS on ``arm-reach-image`` must predict the 9-32 values of an
image embedding from ~1,500 transitions, and its cost is the distance of that *predicted* latent to
the goal image's. On the joint state alone PETS learns the arm well (``arm-reach``, docs/pets.md).
So this agent splits the two:

* the ensemble's state is the ``observation`` only (for the arm: 4 joint angles + 4 velocities,
  the proprioception a real arm has), not the achieved goal;
* a small MLP **head** maps the first ``head_inputs`` observation entries (the arm: the 4 joint
  angles) to the goal space, regressed after every training episode on all the (observation,
  ``achieved_goal``) pairs seen so far (for ``arm-reach-image`` the achieved goal is the embedding
  of the camera frame, so the head learns "what the camera would see" from the joints);
* the planner's per-step cost is ``||head(predicted observation) - desired_goal||`` (+
  ``action_cost ||a||^2``).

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

from teachbot.agents.pets.agent import PETSAgent, PETSConfig, _is_goal_space
from teachbot.agents.pets.propagation import CostFn
from teachbot.config import check, field
from teachbot.registry import register


@dataclass(frozen=True)
class PETSHeadConfig(PETSConfig):
    """PETS' fields, plus the head's."""

    head_inputs: int = field(
        0, "leading observation entries the head reads (0: all; the arm: 4 joint angles)"
    )
    head_hidden: int = field(64, "units per hidden layer of the head MLP (tanh)")
    head_layers: int = field(2, "hidden layers of the head MLP")
    head_lr: float = field(3e-3, "Adam learning rate of the head")
    head_steps: int = field(100, "head gradient steps per refit (after every training episode; warm-started)")
    head_batch: int = field(256, "head minibatch size (all pairs when fewer)")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("head_hidden", "head_layers", "head_steps", "head_batch"):
            check(getattr(self, name) >= 1, name, getattr(self, name), "must be >= 1")
        check(self.head_inputs >= 0, "head_inputs", self.head_inputs, "must be >= 0")
        check(self.head_lr > 0, "head_lr", self.head_lr, "must be > 0")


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
        if not _is_goal_space(observation_space):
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
        # the ensemble models the observation alone: build PETS on a dict space with an empty goal
        empty = gym.spaces.Box(-1.0, 1.0, (0,), np.float32)
        model_space = gym.spaces.Dict(
            {"observation": sp["observation"], "achieved_goal": empty, "desired_goal": empty}
        )
        super().__init__(model_space, action_space, dataclasses.replace(config, state_frame="raw"), seed)
        self.observation_space = observation_space
        self.config = config  # the frame's dropped input (q1) then applies in dataset() and _fold()
        self.head_in = config.head_inputs or obs_dim
        self.head_gen = torch.Generator().manual_seed(seed + 7_919)
        self.head = GoalHead(
            self.head_in, goal_dim, config.head_hidden, config.head_layers, self.head_gen
        ).to(self.device)
        self.head_optim = torch.optim.Adam(self.head.parameters(), lr=config.head_lr, foreach=True)
        self.head_fitted = False

    # -- model state and cost --------------------------------------------------------------------
    def state_of(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs["observation"], np.float32)
        return o.reshape(*(o.shape[:-1] if o.ndim > 1 else ()), -1)

    def _cost(self, obs: Any) -> CostFn | None:
        if self._cost_fn is not None:
            return self._cost_fn
        goal = torch.as_tensor(np.asarray(obs["desired_goal"], np.float32).reshape(-1)).to(self.device)
        head, k, w = self.head, self.head_in, self.config.action_cost

        def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            c = torch.linalg.vector_norm(head(states[..., :k]) - goal, dim=-1)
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
        self.head_fitted = True
        with torch.no_grad():
            mse = float((((h(x) - y) / h.y_std) ** 2).mean())
        return {"head_mse": mse, "head_cpu_s": time.process_time() - t0}

    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        stats = super().on_episode_end(buffer)
        if stats:  # the model was retrained: refit the head on the same data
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
        return s

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.head.load_state_dict(state["head"])
        self.head_optim.load_state_dict(state["head_optim"])
        self.head_gen.set_state(state["head_gen"])
        self.head_fitted = bool(state["head_fitted"])
