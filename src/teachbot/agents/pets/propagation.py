"""Particle propagation through the ensemble: the predicted cost of candidate action sequences.

Teaching Real Robots §2.5: "we used particles of the initial state, and propagate them using the ENN model:
``s^p_{t+1} ~ f_theta(s^p_t, a_t), s^p_0 = s_0``; then we use the state cost function to find the cost
of the series". The three propagation schemes of PETS (Chua et al. 2018, §5):

* ``ts_inf`` (TS∞): each particle keeps one ensemble member for the whole horizon;
* ``ts1`` (TS1): each particle draws a new member at every step;
* ``expectation``: one deterministic particle per candidate follows the members' averaged mean
  (no sampling; it ignores the model's uncertainty, the baseline PETS compares against).

Layout: the P particles of N candidates live in one ``(E, N * P/E, S)`` tensor, member first, so a
step of the horizon is a single batched forward (:func:`~.ensemble.folded_forward`) over members x
candidates x particles. The only Python loop is over the H steps of the horizon, which are
sequential by nature.

Departure from PETS: members are assigned to particles *stratified* (exactly P/E particles per
member, TS1 by a random permutation every step) instead of i.i.d. uniform draws. All particles of
a candidate start at the same state, so the two differ only in how many particles each member
gets; the stratified version has lower variance and keeps the batch rectangular.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import torch
from torch import Tensor

from teachbot.agents.pets.ensemble import FoldedModel, folded_forward

Propagation = Literal["ts1", "ts_inf", "expectation"]
#: cost_fn(states (..., S), actions (..., A)) -> cost (...): lower is better
CostFn = Callable[[Tensor, Tensor], Tensor]

_NAN_COST = 1e6  # a candidate whose predicted trajectory diverges (NaN) is ranked last, as PETS


class ParticleEvaluator:
    """Predicted cost of action sequences (N, H, A) from one start state, under the folded model.

    The cost of a candidate is the mean over its particles of the summed per-step cost
    ``sum_t cost_fn(s_{t+1}, a_t)``; with ``reward_index`` set (the model predicts the reward in
    that output column), the per-step cost is the negated predicted reward instead.
    """

    def __init__(
        self,
        model: FoldedModel,
        state_dim: int,
        particles: int = 20,
        propagation: Propagation = "ts_inf",
        cost_fn: CostFn | None = None,
        reward_index: int | None = None,
        generator: torch.Generator | None = None,
    ):
        if propagation not in ("ts1", "ts_inf", "expectation"):
            raise ValueError(f"propagation={propagation!r}: must be ts1, ts_inf or expectation")
        E = model.members
        if propagation != "expectation" and particles % E != 0:
            raise ValueError(f"particles={particles} must be a multiple of the {E} planning members")
        if cost_fn is None and reward_index is None:
            raise ValueError("need a cost_fn or a model that predicts the reward (reward_index)")
        self.model, self.S = model, state_dim
        self.P = 1 if propagation == "expectation" else particles
        self.propagation = propagation
        self.cost_fn, self.reward_index = cost_fn, reward_index
        self.generator = generator

    def flops(self, n: int, horizon: int) -> int:
        """Model FLOPs of one call on n candidates (the matmuls; the planner's dominant cost)."""
        rows = (
            self.model.members
            * n
            * (1 if self.propagation == "expectation" else self.P // self.model.members)
        )
        return self.model.flops_per_input() * rows * horizon

    def _step_cost(self, s_next: Tensor, out: Tensor, a: Tensor) -> Tensor:
        if self.reward_index is not None:
            return -out[..., self.reward_index]
        assert self.cost_fn is not None
        return self.cost_fn(s_next, a)

    @torch.no_grad()
    def __call__(self, s0: Tensor, actions: Tensor) -> Tensor:
        """s0 (S,), actions (N, H, A) -> cost (N,)."""
        if self.propagation == "expectation":
            return self._expectation(s0, actions)
        N, H, A = actions.shape
        E, K, S = self.model.members, self.P // self.model.members, self.S
        M = N * K
        # actions of particle (e, n, k) = actions[n]: (H, E, N*K, A), one strided copy for the horizon
        acts = actions.permute(1, 0, 2)[:, None, :, None, :].expand(H, E, N, K, A).reshape(H, E, M, A)
        total = torch.zeros(E, M, dtype=actions.dtype, device=actions.device)
        g = self.generator
        ts1 = self.propagation == "ts1"
        # TS-inf: the network input [s, a] lives in one buffer whose first S columns *are* the
        # particles' states (updated in place), so no step concatenates or allocates an input
        x = torch.empty(E, M, S + A, dtype=actions.dtype, device=actions.device)
        s = x[..., :S]
        s.copy_(s0.to(actions.dtype).expand(E, M, S))
        for t in range(H):
            a = acts[t]
            if ts1:  # a fresh member for every particle: permute, step, undo
                perm = torch.randperm(E * M, generator=g, device=actions.device)
                s = s.contiguous()
                xin = torch.cat([s.reshape(E * M, S)[perm], a.reshape(E * M, A)[perm]], -1).view(E, M, S + A)
            else:
                x[..., S:].copy_(a)
                xin = x
            mean, lv = folded_forward(self.model, xin)
            # mean + exp(lv / 2) * z, in place in the noise buffer (same operations, same rounding)
            out = torch.randn(mean.shape, generator=g, dtype=mean.dtype, device=mean.device)
            out.mul_(lv.mul_(0.5).exp_()).add_(mean)
            if ts1:
                flat = torch.empty_like(out.view(E * M, -1))
                flat[perm] = out.view(E * M, -1)
                out = flat.view(E, M, -1)
                s = s + out[..., :S]
            else:
                s.add_(out[..., :S])
            total += self._step_cost(s, out, a)
        total = torch.nan_to_num(total, nan=_NAN_COST, posinf=_NAN_COST)
        return total.view(E, N, K).mean(dim=(0, 2))

    def _expectation(self, s0: Tensor, actions: Tensor) -> Tensor:
        N, H, A = actions.shape
        E, S = self.model.members, self.S
        s = s0.to(actions.dtype).expand(N, S).contiguous()
        total = torch.zeros(N, dtype=actions.dtype, device=actions.device)
        for t in range(H):
            a = actions[:, t]
            x = torch.cat([s, a], -1).expand(E, N, S + A)
            mean, _ = folded_forward(self.model, x)
            out = mean.mean(0)
            s = s + out[..., :S]
            total += self._step_cost(s, out, a)
        return torch.nan_to_num(total, nan=_NAN_COST, posinf=_NAN_COST)


def goal_distance_cost(goal: Tensor, goal_slice: slice, action_weight: float = 0.0) -> CostFn:
    """Per-step cost ``||s[goal_slice] - goal||_2 (+ action_weight ||a||^2)``: distance to the goal.

    The agent keeps the achieved goal (e.g. the tool position) inside the model's state, so the
    predicted state maps to the achieved goal by slicing.
    """

    def cost(states: Tensor, actions: Tensor) -> Tensor:
        c = torch.linalg.vector_norm(states[..., goal_slice] - goal, dim=-1)
        if action_weight:
            c = c + action_weight * (actions**2).sum(-1)
        return c

    return cost
