"""The planner's speed changes of issue 17 keep its results bit-identical (other runs depend on it).

The reference below is the planner as it was before them, verbatim: the last layer unpadded (22
columns for the arm), the network input concatenated afresh at every step, the state and the noise
out of place. Same seeds in, ``torch.equal`` out, for every propagation scheme, both cost paths,
batches spanning several forward blocks, and whole CEM plans of the agent. This is the bmm path
(``cpu_matmul="mkl"``); the oneDNN forward, the CPU default since, rounds differently in the last
bits and is checked against it within float tolerance in tests/pets/test_pets_onednn.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch.nn import functional as F

from teachbot.agents.pets import agent as pets_agent
from teachbot.agents.pets.agent import PETSAgent, PETSConfig
from teachbot.agents.pets.ensemble import (
    FORWARD_BLOCK,
    OUT_PAD,
    FoldedModel,
    ProbabilisticEnsemble,
    bound_logvar,
    folded_forward,
)
from teachbot.agents.pets.propagation import ParticleEvaluator, goal_distance_cost


def _unpadded(f: FoldedModel) -> FoldedModel:
    o2 = 2 * f.max_logvar.shape[0]
    return f._replace(
        weights=[*f.weights[:-1], f.weights[-1][..., :o2].contiguous()],
        biases=[*f.biases[:-1], f.biases[-1][..., :o2].contiguous()],
    )


def _ref_forward(model: FoldedModel, x: torch.Tensor, block: int = FORWARD_BLOCK):
    """The previous folded_forward (blocked bmm, in-place bias and swish), on an unpadded model."""
    E, B = x.shape[0], x.shape[1]
    last = len(model.weights) - 1
    out = torch.empty(E, B, model.weights[-1].shape[-1], dtype=x.dtype)
    for r0 in range(0, B, block):
        rows = min(block, B - r0)
        h = x[:, r0 : r0 + rows]
        for i in range(last + 1):
            w = model.weights[i]
            buf = out[:, r0 : r0 + rows] if i == last else torch.empty(E, rows, w.shape[-1])
            torch.bmm(h, w, out=buf)
            buf.add_(model.biases[i])
            if i < last:
                F.silu(buf, inplace=True)
            h = buf
    o = model.max_logvar.shape[0]
    mean, lv = out[..., :o], out[..., o:]
    return mean, bound_logvar(lv, model.max_logvar, model.min_logvar) + model.logvar_shift


def _ref_evaluate(ev: ParticleEvaluator, s0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """The previous ParticleEvaluator.__call__ (ts1 / ts_inf), on the unpadded model."""
    model = _unpadded(ev.model)
    N, H, A = actions.shape
    E, K, S = model.members, ev.P // model.members, ev.S
    M = N * K
    acts = actions.permute(1, 0, 2)[:, None, :, None, :].expand(H, E, N, K, A).reshape(H, E, M, A)
    s = s0.to(actions.dtype).expand(E, M, S).contiguous()
    total = torch.zeros(E, M, dtype=actions.dtype)
    g = ev.generator
    for t in range(H):
        a = acts[t]
        if ev.propagation == "ts1":
            perm = torch.randperm(E * M, generator=g)
            x = torch.cat([s.reshape(E * M, S)[perm], a.reshape(E * M, A)[perm]], -1).view(E, M, S + A)
        else:
            x = torch.cat([s, a], -1)
        mean, lv = _ref_forward(model, x)
        out = mean + torch.exp(0.5 * lv) * torch.randn(mean.shape, generator=g, dtype=mean.dtype)
        if ev.propagation == "ts1":
            flat = torch.empty_like(out.view(E * M, -1))
            flat[perm] = out.view(E * M, -1)
            out = flat.view(E, M, -1)
        s = s + out[..., :S]
        total += ev._step_cost(s, out, a)
    total = torch.nan_to_num(total, nan=1e6, posinf=1e6)
    return total.view(E, N, K).mean(dim=(0, 2))


def _model(S: int, A: int, out: int, hidden: int = 32, members: int = 5) -> FoldedModel:
    g = torch.Generator().manual_seed(0)
    m = ProbabilisticEnsemble(S + A, out, members=members, hidden=hidden, layers=3, generator=g)
    m.fit_normaliser(torch.randn(64, S + A, generator=g) * 2, torch.randn(64, out, generator=g) * 0.2)
    with torch.no_grad():
        m.max_logvar.fill_(-2.0)
    return m.folded(elites_only=False)


def test_the_padding_is_zero_columns_and_not_counted():
    f = _model(11, 4, 11)
    assert f.weights[-1].shape[-1] == 24 and 24 % OUT_PAD == 0
    assert not f.weights[-1][..., 22:].any() and not f.biases[-1][..., 22:].any()
    u = _unpadded(f)
    assert f.flops_per_input() == u.flops_per_input() == 2 * (15 * 32 + 32 * 32 * 2 + 32 * 22)


@pytest.mark.parametrize("rows", [7, FORWARD_BLOCK + 45])  # one block; several, the last partial
def test_forward_is_bit_identical_to_the_unpadded_one(rows):
    f = _model(11, 4, 11, hidden=64)
    x = torch.randn(5, rows, 15, generator=torch.Generator().manual_seed(1))
    for a, b in zip(folded_forward(f, x), _ref_forward(_unpadded(f), x)):
        assert torch.equal(a, b)


@pytest.mark.parametrize("propagation", ["ts_inf", "ts1"])
@pytest.mark.parametrize("reward", [False, True])
def test_evaluator_is_bit_identical_to_the_previous_one(propagation, reward):
    S, A = 11, 4
    f = _model(S, A, S + int(reward))
    goal = torch.tensor([0.1, -0.2, 0.3])
    cost = None if reward else goal_distance_cost(goal, slice(8, 11), action_weight=0.05)
    s0 = torch.randn(S, generator=torch.Generator().manual_seed(2))
    acts = torch.rand(60, 6, A, generator=torch.Generator().manual_seed(3)) * 2 - 1
    got, ref = [], []
    for out, fn in ((got, None), (ref, _ref_evaluate)):
        ev = ParticleEvaluator(
            f, S, 10, propagation, cost, S if reward else None, torch.Generator().manual_seed(4)
        )
        for _ in range(2):  # the generator's stream carries over between calls
            out.append(ev(s0, acts) if fn is None else fn(ev, s0, acts))
    assert all(torch.equal(a, b) for a, b in zip(got, ref))
    assert got[0].shape == (60,) and not torch.equal(got[0], got[1])


def _arm_agent(seed: int) -> PETSAgent:
    box = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float32)  # noqa: E731
    obs = spaces.Dict({"observation": box(8), "achieved_goal": box(3), "desired_goal": box(3)})
    cfg = PETSConfig(
        hidden=48, layers=3, population=60, elites=6, horizon=5, iterations=2, device="cpu", cpu_matmul="mkl"
    )
    ag = PETSAgent(obs, spaces.Box(-1.0, 1.0, (4,), np.float32), cfg, seed=seed)
    ag.trained = True
    return ag


def test_cem_plans_of_the_agent_are_bit_identical(monkeypatch, arm_goal_obs):
    """Three warm-started MPC steps of the agent vs the same agent planning with the previous code."""
    obs = arm_goal_obs
    new = _arm_agent(5)
    plans_new = [new.plan(o) for o in obs]
    old = _arm_agent(5)
    monkeypatch.setattr(pets_agent.ParticleEvaluator, "__call__", _ref_evaluate)
    plans_old = [old.plan(o) for o in obs]
    for a, b in zip(plans_new, plans_old):
        assert torch.equal(a.actions, b.actions) and torch.equal(a.mean, b.mean) and a.cost == b.cost
