"""CEM / random shooting (seed 000 §2.5): known optimum, the exact update rule, bounds, sampling."""

from __future__ import annotations

import math

import torch

from teachbot.agents.pets.cem import CEM, RandomShooting, truncated_normal


def _quadratic(target: torch.Tensor):
    return lambda acts: ((acts - target) ** 2).sum(dim=(1, 2))


def test_cem_finds_the_optimum_of_a_quadratic() -> None:
    g = torch.Generator().manual_seed(0)
    target = torch.tensor([[0.3, -0.5], [0.7, 0.1], [-0.2, 0.6], [0.0, -0.8]])  # (H=4, A=2), inside bounds
    cem = CEM(-torch.ones(2), torch.ones(2), horizon=4, population=300, elites=30, iterations=15, generator=g)
    res = cem.plan(_quadratic(target))
    # the elites' mean concentrates on the minimiser: within 1 cm-equivalent of every coordinate
    assert torch.allclose(res.actions, target, atol=0.01), res.actions
    assert res.history[-1] < res.history[0]  # the best cost improves over iterations


def test_cem_optimum_outside_the_bounds_lands_on_the_bound() -> None:
    g = torch.Generator().manual_seed(1)
    target = torch.tensor([[2.0, -3.0]])  # outside [-1, 1]^2: the constrained optimum is (1, -1)
    seen = []

    def obj(acts: torch.Tensor) -> torch.Tensor:
        seen.append(acts)
        return _quadratic(target)(acts)

    res = CEM(-torch.ones(2), torch.ones(2), 1, 200, 20, 10, generator=g).plan(obj)
    allv = torch.cat(seen)
    assert allv.min() >= -1 and allv.max() <= 1  # every candidate respects the action bounds
    # the constrained optimum is the corner (1, -1), cost 5.0. CEM with PETS' variance cap creeps
    # towards a bound (the cap shrinks sigma there), so ask for what it reliably reaches: a cost below
    # that of any point of the box shrunk by 0.1 (best: (0.9, -0.9), cost 5.62)
    assert float(_quadratic(target)(res.actions[None])) < 5.62
    assert res.actions[0, 0] > 0.95


def test_cem_update_is_the_seeds_alpha_smoothing() -> None:
    """One iteration, replayed by hand: mu1 = a mean(elites) + (1 - a) mu0 and the answer = mean(elites)."""
    low, high = -torch.ones(3), torch.ones(3)
    alpha, N, J, H = 0.3, 50, 7, 2
    mu0 = torch.tensor([[0.2, -0.1, 0.0], [0.5, 0.4, -0.6]])
    captured = {}

    def obj(acts: torch.Tensor) -> torch.Tensor:
        captured["a"] = acts.clone()
        return acts[..., 0].sum(-1) - acts[..., 2].sum(-1)  # any fixed ranking

    cem = CEM(low, high, H, N, J, 1, alpha, generator=torch.Generator().manual_seed(3))
    res = cem.plan(obj, mu0)
    a = captured["a"]
    elite = a[torch.argsort(obj(a))[:J]]
    assert torch.allclose(res.actions, elite.mean(0), atol=1e-6)
    assert torch.allclose(res.mean, alpha * elite.mean(0) + (1 - alpha) * mu0, atol=1e-6)
    # the samples were drawn with std = min(sqrt(init var), distance-to-bound / 2)
    cap = torch.minimum((mu0 - low) / 2, (high - mu0) / 2)
    std = torch.minimum(torch.full_like(mu0, 0.5), cap)  # init var = ((high - low) / 4)^2 -> std 0.5
    z = (a - mu0) / std
    assert z.abs().max() <= 2.0 + 1e-4  # truncated at 2 sigma
    assert a.min() >= -1 and a.max() <= 1


def test_truncated_normal_moments() -> None:
    z = truncated_normal((400_000,), torch.Generator().manual_seed(0), torch.float64)
    assert z.abs().max() <= 2.0
    # variance of N(0,1) truncated to [-2, 2]: 1 - 2 * 2 phi(2) / (Phi(2) - Phi(-2)) = 0.7737...
    phi2 = math.exp(-2.0) / math.sqrt(2 * math.pi)
    mass = math.erf(2 / math.sqrt(2))
    assert abs(float(z.var()) - (1 - 4 * phi2 / mass)) < 0.005
    assert abs(float(z.mean())) < 0.005


def test_random_shooting_returns_the_best_sample() -> None:
    g = torch.Generator().manual_seed(0)
    captured = {}
    target = torch.tensor([[0.5, 0.5]])

    def obj(acts: torch.Tensor) -> torch.Tensor:
        captured["a"] = acts.clone()
        return _quadratic(target)(acts)

    rs = RandomShooting(-torch.ones(2), torch.ones(2), horizon=1, population=500, generator=g)
    res = rs.plan(obj)
    costs = obj(captured["a"])
    assert torch.equal(res.actions, captured["a"][torch.argmin(costs)])
    assert float(costs.min()) < 0.01  # 500 uniform draws in [-1,1]^2 land within 0.1 of the target
    assert captured["a"].min() >= -1 and captured["a"].max() <= 1


def test_cem_is_seeded() -> None:
    target = torch.tensor([[0.1, 0.2]])
    r1 = CEM(-torch.ones(2), torch.ones(2), 1, 64, 8, 3, generator=torch.Generator().manual_seed(5)).plan(
        _quadratic(target)
    )
    r2 = CEM(-torch.ones(2), torch.ones(2), 1, 64, 8, 3, generator=torch.Generator().manual_seed(5)).plan(
        _quadratic(target)
    )
    assert torch.equal(r1.actions, r2.actions)
