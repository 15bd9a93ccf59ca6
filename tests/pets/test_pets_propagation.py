"""Batched particle propagation equals a reference loop over members, candidates and particles."""

from __future__ import annotations

import pytest
import torch

from teachbot.agents.pets.ensemble import FoldedModel, ProbabilisticEnsemble, bound_logvar
from teachbot.agents.pets.propagation import ParticleEvaluator, goal_distance_cost

S, A = 3, 2


def _model(reward: bool = False) -> FoldedModel:
    g = torch.Generator().manual_seed(0)
    m = ProbabilisticEnsemble(S + A, S + int(reward), members=2, hidden=8, layers=2, generator=g)
    m.fit_normaliser(
        torch.randn(50, S + A, generator=g) * 2, torch.randn(50, S + int(reward), generator=g) * 0.3
    )
    with torch.no_grad():
        m.max_logvar.fill_(-1.0)  # a noticeable but bounded noise, so the noise path is exercised
    return m.folded(elites_only=False)


def _one(f: FoldedModel, e: int, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """One member on one input row, written out layer by layer (the reference)."""
    h = x
    for i, (w, b) in enumerate(zip(f.weights, f.biases)):
        h = h @ w[e] + b[e, 0]
        if i < len(f.weights) - 1:
            h = h * torch.sigmoid(h)
    o = f.max_logvar.shape[0]  # columns past 2 o: the last layer's zero padding
    return h[:o], bound_logvar(h[o : 2 * o], f.max_logvar, f.min_logvar) + f.logvar_shift


def _cost(goal: torch.Tensor):
    return goal_distance_cost(goal, slice(1, 3), action_weight=0.1)


def _reference(f: FoldedModel, s0, actions, P, mode, seed, goal, reward=False):
    """Loops over steps, members, candidates, particles; replays the batched code's random draws."""
    g = torch.Generator().manual_seed(seed)
    N, H, _ = actions.shape
    E = f.members
    K = P // E
    M = N * K
    cost_fn = _cost(goal)
    s = {(e, n, k): s0.clone() for e in range(E) for n in range(N) for k in range(K)}
    total = torch.zeros(N)
    for t in range(H):
        perm = torch.randperm(E * M, generator=g) if mode == "ts1" else None
        eps = torch.randn((E, M, S + int(reward)), generator=g)
        new = {}
        for e in range(E):
            for n in range(N):
                for k in range(K):
                    c = e * M + n * K + k  # canonical flat index of particle (e, n, k)
                    if perm is None:
                        member, noise = e, eps[e, n * K + k]
                    else:  # the slot j that holds particle c after the permutation decides its member
                        j = int((perm == c).nonzero())
                        member, noise = j // M, eps.view(E * M, -1)[j]
                    a = actions[n, t]
                    mean, lv = _one(f, member, torch.cat([s[(e, n, k)], a]))
                    out = mean + torch.exp(0.5 * lv) * noise
                    new[(e, n, k)] = s[(e, n, k)] + out[:S]
                    step = -out[S] if reward else cost_fn(new[(e, n, k)], a)
                    total[n] += step / P
        s = new
    return total


@pytest.mark.parametrize("mode", ["ts_inf", "ts1"])
def test_batched_propagation_equals_reference_loop(mode: str) -> None:
    f = _model()
    g = torch.Generator().manual_seed(1)
    s0 = torch.randn(S, generator=g)
    actions = torch.rand(3, 4, A, generator=g) * 2 - 1  # N=3 candidates, H=4
    goal = torch.tensor([0.5, -0.2])
    ev = ParticleEvaluator(
        f, S, particles=4, propagation=mode, cost_fn=_cost(goal), generator=torch.Generator().manual_seed(7)
    )
    batched = ev(s0, actions)
    ref = _reference(f, s0, actions, 4, mode, 7, goal)
    assert torch.allclose(batched, ref, atol=1e-4), (batched, ref)


def test_predicted_reward_path_equals_reference_loop() -> None:
    f = _model(reward=True)
    g = torch.Generator().manual_seed(2)
    s0 = torch.randn(S, generator=g)
    actions = torch.rand(2, 3, A, generator=g) * 2 - 1
    ev = ParticleEvaluator(
        f, S, particles=2, propagation="ts_inf", reward_index=S, generator=torch.Generator().manual_seed(3)
    )
    ref = _reference(f, s0, actions, 2, "ts_inf", 3, torch.zeros(2), reward=True)
    assert torch.allclose(ev(s0, actions), ref, atol=1e-4)


def test_expectation_is_the_deterministic_member_average() -> None:
    f = _model()
    g = torch.Generator().manual_seed(4)
    s0 = torch.randn(S, generator=g)
    actions = torch.rand(3, 4, A, generator=g) * 2 - 1
    goal = torch.tensor([0.1, 0.3])
    ev = ParticleEvaluator(f, S, particles=20, propagation="expectation", cost_fn=_cost(goal))
    ref = torch.zeros(3)
    for n in range(3):
        s = s0.clone()
        for t in range(4):
            x = torch.cat([s, actions[n, t]])
            mean = sum(_one(f, e, x)[0] for e in range(f.members)) / f.members
            s = s + mean
            ref[n] += _cost(goal)(s, actions[n, t])
    out = ev(s0, actions)
    assert torch.allclose(out, ref, atol=1e-4)
    assert torch.equal(out, ev(s0, actions))  # no sampling: identical on a second call
    assert ev.flops(3, 4) == f.flops_per_input() * f.members * 3 * 4


def test_particles_must_split_evenly_over_members() -> None:
    with pytest.raises(ValueError, match="multiple"):
        ParticleEvaluator(_model(), S, particles=3, propagation="ts_inf", cost_fn=_cost(torch.zeros(2)))
