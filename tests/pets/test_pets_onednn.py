"""The oneDNN forward of the planner (``cpu_matmul="onednn"``, the CPU default) computes what the
bmm forward computes.

oneDNN sums the products in another order than MKL and evaluates the swish with its own exp, so the
outputs differ from the bmm path in the last bits (relative ~1e-6), not bit for bit: the checks are
float tolerances against a plain per-member, per-layer reference in float64 and against the bmm
path, and the agent's whole CEM plans, whose actions are means of sampled candidates, come out
identical as long as the predicted costs rank the candidates the same way (they do on these seeds).
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch
from gymnasium import spaces

from teachbot.agents.pets import ensemble
from teachbot.agents.pets.agent import PETSAgent, PETSConfig
from teachbot.agents.pets.ensemble import (
    ONEDNN_BLOCK,
    ONEDNN_FIRST_LAYER_MIN_ROWS,
    FoldedModel,
    ProbabilisticEnsemble,
    bound_logvar,
    folded_forward,
    onednn_available,
    use_onednn,
    with_onednn,
)
from teachbot.agents.pets.propagation import ParticleEvaluator, goal_distance_cost

pytestmark = pytest.mark.skipif(not onednn_available(), reason="this torch has no oneDNN")


def _model(S: int = 11, A: int = 4, out: int = 11, hidden: int = 64, layers: int = 3) -> FoldedModel:
    g = torch.Generator().manual_seed(0)
    m = ProbabilisticEnsemble(S + A, out, members=5, hidden=hidden, layers=layers, generator=g)
    m.fit_normaliser(torch.randn(64, S + A, generator=g) * 2, torch.randn(64, out, generator=g) * 0.2)
    with torch.no_grad():
        for b in m.biases:
            b.normal_(0.0, 0.3, generator=g)
        m.max_logvar.fill_(-2.0)
    return m.folded(elites_only=False)


@pytest.fixture(autouse=True)
def one_thread():
    """The planner's setting (configs and benchmarks: 1 thread), where the size rule is measured."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def any_size(monkeypatch):
    """oneDNN for every batch (the tests' models are below the size where the planner takes it)."""
    monkeypatch.setattr(ensemble, "ONEDNN_MIN_WORK", 0)


def test_small_batches_and_models_stay_on_bmm():
    """The size rule: the realtime batch of a 4 x 200 model takes oneDNN, the arm preset's 3 x 128
    model at the same batch (bmm as fast there) and tiny models do not, so their plans are unchanged."""
    g = torch.Generator().manual_seed(0)
    big = with_onednn(ProbabilisticEnsemble(15, 11, 5, 200, 4, generator=g).folded())
    arm = with_onednn(ProbabilisticEnsemble(15, 11, 5, 128, 3, generator=g).folded())
    assert use_onednn(big, 100, 1) and use_onednn(big, 50, 1) and not use_onednn(big, 40, 1)
    assert not use_onednn(arm, 100, 1) and use_onednn(arm, 200, 1)
    assert not use_onednn(big._replace(onednn=None), 10_000, 1)
    assert not use_onednn(big, 100, 2) and use_onednn(big, 1600, 2)  # threads need more work per call


def _reference(f: FoldedModel, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Member by member, layer by layer, in float64: ``h @ W + b`` then ``h * sigmoid(h)``."""
    E, last = f.members, len(f.weights) - 1
    o = f.max_logvar.shape[0]
    outs = []
    for e in range(E):
        h = x[e].double()
        for i, (w, b) in enumerate(zip(f.weights, f.biases)):
            h = h @ w[e].double() + b[e, 0].double()
            if i < last:
                h = h * torch.sigmoid(h)
        outs.append(h)
    out = torch.stack(outs)
    lv = bound_logvar(out[..., o : 2 * o], f.max_logvar.double(), f.min_logvar.double())
    return out[..., :o].float(), (lv + f.logvar_shift.double()).float()


@pytest.mark.parametrize(
    "rows", [7, ONEDNN_FIRST_LAYER_MIN_ROWS + 13, ONEDNN_BLOCK + 45]
)  # first layer by bmm; by oneDNN; several row blocks, the last partial
@pytest.mark.parametrize("layers", [1, 3])
def test_onednn_forward_matches_a_plain_reference_and_the_bmm_path(rows, layers, any_size):
    f = _model(layers=layers)
    p = with_onednn(f)
    assert p.onednn is not None and f.onednn is None
    x = torch.randn(5, rows, 15, generator=torch.Generator().manual_seed(1)) * 2
    got, bmm, ref = folded_forward(p, x), folded_forward(f, x), _reference(f, x)
    for a, b, r in zip(got, bmm, ref):
        assert a.shape == r.shape == (5, rows, 11)
        torch.testing.assert_close(a, r, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


def test_onednn_forward_takes_the_expanded_input_of_the_expectation_path(any_size):
    f = _model()
    x = torch.randn(40, 15, generator=torch.Generator().manual_seed(2)).expand(5, 40, 15)
    for a, r in zip(folded_forward(with_onednn(f), x), _reference(f, x.contiguous())):
        torch.testing.assert_close(a, r, rtol=1e-5, atol=1e-5)


def test_packed_model_deep_copies_and_pickles_by_packing_again(any_size):
    p = with_onednn(_model())
    x = torch.randn(5, 9, 15, generator=torch.Generator().manual_seed(3))
    want = folded_forward(p, x)
    for q in (copy.deepcopy(p), pickle.loads(pickle.dumps(p))):
        assert q.onednn is not None
        assert all(torch.equal(a, b) for a, b in zip(folded_forward(q, x), want))


def test_with_onednn_leaves_other_dtypes_unpacked():
    f = _model()
    d = f._replace(weights=[w.double() for w in f.weights])
    assert with_onednn(d).onednn is None


@pytest.mark.parametrize("propagation", ["ts_inf", "ts1", "expectation"])
def test_evaluator_costs_match_the_bmm_path(propagation, any_size):
    f = _model()
    cost = goal_distance_cost(torch.tensor([0.1, -0.2, 0.3]), slice(8, 11), action_weight=0.05)
    s0 = torch.randn(11, generator=torch.Generator().manual_seed(2))
    acts = torch.rand(60, 6, 4, generator=torch.Generator().manual_seed(3)) * 2 - 1
    costs = []
    for model in (f, with_onednn(f)):
        ev = ParticleEvaluator(model, 11, 10, propagation, cost, None, torch.Generator().manual_seed(4))
        costs.append(ev(s0, acts))
    torch.testing.assert_close(costs[1], costs[0], rtol=1e-5, atol=1e-6)


def _agent(matmul: str, seed: int, **kw) -> PETSAgent:
    box = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float32)  # noqa: E731
    obs = spaces.Dict({"observation": box(8), "achieved_goal": box(3), "desired_goal": box(3)})
    cfg = PETSConfig(device="cpu", cpu_matmul=matmul, **kw)
    ag = PETSAgent(obs, spaces.Box(-1.0, 1.0, (4,), np.float32), cfg, seed=seed)
    g = torch.Generator().manual_seed(seed)  # a model whose predictions move the state noticeably
    m = ag.model
    with torch.no_grad():
        for w in m.weights:
            w.mul_(3.0)
        for b in m.biases:
            b.normal_(0.0, 0.3, generator=g)
        m.max_logvar.fill_(-3.0)
        m.fit_normaliser(
            torch.randn(256, m.in_dim, generator=g), torch.randn(256, m.out_dim, generator=g) * 0.05
        )
    ag.trained = True
    return ag


@pytest.mark.parametrize(
    "kw",
    [
        dict(hidden=96, layers=3, population=240, elites=12, horizon=5, iterations=2),
        dict(),  # the realtime preset (the defaults)
        dict(particles=20, population=400, elites=40, horizon=6, iterations=2),  # PETS' CEM, shorter H
    ],
)
def test_cem_plans_match_the_bmm_path(kw, arm_goal_obs):
    """Warm-started MPC steps: the same actions and the predicted cost within float tolerance."""
    obs = arm_goal_obs
    new, old = _agent("onednn", 5, **kw), _agent("mkl", 5, **kw)
    assert new.evaluator(obs[0]).model.onednn is not None and old.evaluator(obs[0]).model.onednn is None
    c = new.config
    assert use_onednn(new.evaluator(obs[0]).model, c.population * c.particles // 5, 1)
    for o in obs:
        a, b = new.plan(o), old.plan(o)
        assert torch.equal(a.actions, b.actions) and torch.equal(a.mean, b.mean)
        assert a.cost == pytest.approx(b.cost, rel=1e-5)


def test_cpu_matmul_is_checked():
    with pytest.raises(Exception, match="cpu_matmul"):
        PETSConfig(cpu_matmul="blas")  # type: ignore[arg-type]
