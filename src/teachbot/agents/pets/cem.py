"""Action-sequence optimisers for MPC: the cross-entropy method and random shooting.

CEM as Teaching Real Robots §2.5 writes it ("The Optimizer - Cross-Entropy Maximizer"):

    A_i = {a^i_0, ..., a^i_{H-1}},  a^i_t ~ N(mu^m_t, Sigma^m_t)          (sample N sequences)
    A_elites = sort(A_i)[:J]                                               (J lowest predicted cost)
    mu^{m+1}_t    = alpha * mean(A_elites) + (1 - alpha) * mu^m_t
    Sigma^{m+1}_t = alpha * var(A_elites)  + (1 - alpha) * Sigma^m_t
    after m iterations the answer is the mean of the elites.

``alpha`` weighs the *new* statistics, as the seed writes it. PETS' code (and mbrl-lib) write the
same update with alpha on the *old* ones and use 0.1, so our default ``alpha = 0.9`` is the same
smoothing. Action bounds (as PETS): the variance is capped so that two standard deviations stay
inside the bounds, ``Sigma <= min((mu - low)/2, (high - mu)/2)^2``, and samples are drawn from the
normal truncated at +-2 sigma (exactly, by inverse CDF), so every candidate is within bounds.
(We also tried truncating at the bounds without the cap: it converged no closer to an optimum on
a bound, so we kept PETS' rule.) Everything is batched over the population and the horizon; the
only loop is over iterations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

Objective = Callable[[Tensor], Tensor]  # (N, H, A) action sequences -> (N,) cost, lower is better

_SQRT2 = math.sqrt(2.0)


def truncated_normal(
    shape: tuple[int, ...], generator: torch.Generator | None, dtype: torch.dtype, bound: float = 2.0
) -> Tensor:
    """Standard normal samples truncated to [-bound, bound], by inverse CDF (exact, seeded)."""
    lo = 0.5 * (1.0 + math.erf(-bound / _SQRT2))
    dev = generator.device if generator is not None else None  # draw where the generator lives
    u = torch.rand(shape, generator=generator, dtype=dtype, device=dev) * (1.0 - 2.0 * lo) + lo
    return (_SQRT2 * torch.erfinv(2.0 * u - 1.0)).clamp_(-bound, bound)


@dataclass
class PlanResult:
    """actions: (H, A) the plan; mean: (H, A) the smoothed sampling mean (warm start of the next
    step); cost: predicted cost of the plan's elites (mean); history: best cost per iteration."""

    actions: Tensor
    mean: Tensor
    cost: float
    history: list[float]


class CEM:
    """Cross-entropy method over (H, A) action sequences within [low, high] (module docstring)."""

    def __init__(
        self,
        low: Tensor,
        high: Tensor,
        horizon: int,
        population: int = 400,
        elites: int = 40,
        iterations: int = 5,
        alpha: float = 0.9,
        min_var: float = 1e-6,
        generator: torch.Generator | None = None,
    ):
        if not 0 < elites <= population:
            raise ValueError(f"elites={elites}: must be in (0, population={population}]")
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha={alpha}: must be in (0, 1]")
        if iterations < 1 or horizon < 1:
            raise ValueError(f"iterations={iterations}, horizon={horizon}: must be >= 1")
        self.low, self.high = low, high
        self.H, self.N, self.J, self.iterations, self.alpha = horizon, population, elites, iterations, alpha
        self.min_var = min_var
        self.generator = generator
        self.init_var = ((high - low) ** 2 / 16.0).expand(horizon, -1)  # PETS: ((high - low) / 4)^2

    def plan(self, objective: Objective, init_mean: Tensor | None = None) -> PlanResult:
        low, high = self.low, self.high
        mu = ((low + high) / 2).expand(self.H, -1).clone() if init_mean is None else init_mean.clone()
        var = self.init_var.clone()
        history: list[float] = []
        answer, cost = mu, float("nan")
        for _ in range(self.iterations):
            cap = torch.minimum((mu - low) / 2, (high - mu) / 2).clamp_min(0) ** 2
            std = torch.minimum(var, cap).clamp_min(self.min_var).sqrt()
            z = truncated_normal((self.N, self.H, mu.shape[-1]), self.generator, mu.dtype)
            samples = torch.clamp(mu + std * z, low, high)  # the clamp only guards rounding at the bounds
            costs = objective(samples)
            elite_cost, idx = torch.topk(costs, self.J, largest=False, sorted=False)
            elite = samples[idx]
            answer = elite.mean(0)
            mu = self.alpha * answer + (1 - self.alpha) * mu
            var = self.alpha * elite.var(0, unbiased=False) + (1 - self.alpha) * var
            cost = float(elite_cost.mean())
            history.append(float(elite_cost.min()))
        return PlanResult(answer, mu, cost, history)


class RandomShooting:
    """Plain random shooting: N uniform sequences, the one with the lowest predicted cost."""

    def __init__(
        self,
        low: Tensor,
        high: Tensor,
        horizon: int,
        population: int = 400,
        generator: torch.Generator | None = None,
    ):
        self.low, self.high, self.H, self.N, self.generator = low, high, horizon, population, generator
        self.iterations = 1

    def plan(self, objective: Objective, init_mean: Tensor | None = None) -> PlanResult:
        u = torch.rand(
            (self.N, self.H, self.low.shape[-1]),
            generator=self.generator,
            dtype=self.low.dtype,
            device=self.low.device,
        )
        samples = self.low + (self.high - self.low) * u
        if init_mean is not None:  # keep the shifted previous plan as one candidate (never worse)
            samples[0] = init_mean
        costs = objective(samples)
        i = int(torch.argmin(costs))
        return PlanResult(samples[i], samples[i], float(costs[i]), [float(costs[i])])
