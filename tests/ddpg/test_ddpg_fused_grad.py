"""The hand-written backward of the fused DDPG update (``DDPGCore.gradients``) against autograd and
against central finite differences of the losses, in float64 (tight) and float32 (the dtype used)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.agents.ddpg.agent import DDPGLosses, mlp
from teachbot.agents.ddpg.fused import DDPGCore

GAMMA, L2, CLIP = 0.98, 1.0, (-50.0, 0.0)


def nets(seed: int, d_s: int, d_a: int, hidden: tuple[int, ...], dtype: torch.dtype):
    torch.manual_seed(seed)
    actor = mlp(d_s, hidden, d_a, torch.nn.Tanh()).to(dtype)
    critic = mlp(d_s + d_a, hidden, 1).to(dtype)
    for p in [*actor.parameters(), *critic.parameters()]:  # larger weights: fewer dead units, bigger q
        p.data.mul_(2.0)
    return actor, critic


def batch(seed: int, S: int, B: int, d_s: int, d_a: int, dtype: torch.dtype):
    g = torch.Generator().manual_seed(seed)
    x, x2 = torch.randn(S, B, d_s, generator=g, dtype=dtype), torch.randn(S, B, d_s, generator=g, dtype=dtype)
    a = torch.rand(S, B, d_a, generator=g, dtype=dtype) * 2 - 1
    r = -torch.randint(0, 2, (S, B), generator=g).to(dtype)
    done = (torch.rand(S, B, generator=g) < 0.2).to(dtype)
    return x, a, r, x2, done


def autograd_reference(actor, critic, x, a, r, x2, done):
    """Critic and actor gradients and the three logged numbers, as the autograd agent computed them."""
    y = DDPGLosses.target(critic, actor, r, x2, done, GAMMA, CLIP)  # targets = the nets (a fresh core)
    lc, q = DDPGLosses.critic(critic, x, a, y)
    gc = torch.autograd.grad(lc, list(critic.parameters()))
    la = DDPGLosses.actor(actor, critic, x, L2)
    ga = torch.autograd.grad(la, list(actor.parameters()))
    return gc, ga, (lc.item(), la.item(), q.mean().item())


def core_grads(core: DDPGCore, k: int, which: str, grads) -> list[torch.Tensor]:
    net = grads[0] if which == "actor" else grads[1]
    out = []
    for i in range(net.n_layers):
        out += [net.W(i)[k], net.b(i)[k, 0]]
    return out


@pytest.mark.parametrize("hidden", [(6, 5), (40, 33)])  # 33/40 columns: the transposed small-side products
def test_fused_gradients_match_autograd_float64(hidden):
    d_s, d_a, B, S = 5, 2, 9, 2
    pairs = [nets(s, d_s, d_a, hidden, torch.float64) for s in range(S)]
    core = DDPGCore(
        [p[0] for p in pairs], [p[1] for p in pairs], 1e-3, 1e-3, GAMMA, 0.05, L2, CLIP, torch.device("cpu")
    )
    x, a, r, x2, done = batch(0, S, B, d_s, d_a, torch.float64)
    losses, ag, cg = core.gradients(x, a, r, x2, done)
    for k, (actor, critic) in enumerate(pairs):
        gc, ga, logged = autograd_reference(actor, critic, x[k], a[k], r[k], x2[k], done[k])
        np.testing.assert_allclose(losses[k].numpy(), logged, rtol=1e-12, atol=1e-12)
        for mine, ref in zip(core_grads(core, k, "critic", (ag, cg)), gc):
            torch.testing.assert_close(mine, ref, rtol=1e-10, atol=1e-12)
        for mine, ref in zip(core_grads(core, k, "actor", (ag, cg)), ga):
            torch.testing.assert_close(mine, ref, rtol=1e-10, atol=1e-12)
        assert any(g.abs().max() > 1e-3 for g in ga) and any(g.abs().max() > 1e-3 for g in gc)  # not vacuous


def test_fused_gradients_match_finite_differences():
    """Central differences of the critic and actor losses (float64, the reference maths of
    DDPGLosses) at 40 random weight coordinates of each network agree with the hand-written backward."""
    d_s, d_a, B = 4, 3, 11
    actor, critic = nets(1, d_s, d_a, (7, 6), torch.float64)
    core = DDPGCore([actor], [critic], 1e-3, 1e-3, GAMMA, 0.05, L2, CLIP, torch.device("cpu"))
    x, a, r, x2, done = batch(1, 1, B, d_s, d_a, torch.float64)
    _, ag, cg = core.gradients(x, a, r, x2, done)
    with torch.no_grad():
        y = DDPGLosses.target(critic, actor, r[0], x2[0], done[0], GAMMA, CLIP).clone()  # fixed targets

    def critic_loss() -> float:
        with torch.no_grad():
            return DDPGLosses.critic(critic, x[0], a[0], y)[0].item()

    def actor_loss() -> float:
        with torch.no_grad():
            return DDPGLosses.actor(actor, critic, x[0], L2).item()

    rng = np.random.default_rng(0)
    h = 1e-6
    for which, module, loss in (("critic", critic, critic_loss), ("actor", actor, actor_loss)):
        params = list(module.parameters())
        mine = core_grads(core, 0, which, (ag, cg))
        checked = 0
        for _ in range(40):
            i = int(rng.integers(len(params)))
            j = int(rng.integers(params[i].numel()))
            p = params[i].data.view(-1)
            p0 = p[j].item()
            p[j] = p0 + h
            up = loss()
            p[j] = p0 - h
            down = loss()
            p[j] = p0
            fd = (up - down) / (2 * h)
            g = mine[i].reshape(-1)[j].item()
            assert abs(fd - g) <= 1e-6 * max(1.0, abs(fd)), (which, i, j, fd, g)
            checked += abs(fd) > 1e-4
        assert checked >= 10, (which, checked)  # most probes hit live units


def test_fused_gradients_match_autograd_float32():
    d_s, d_a, B = 13, 4, 64
    actor, critic = nets(2, d_s, d_a, (64, 64), torch.float32)
    core = DDPGCore([actor], [critic], 1e-3, 1e-3, GAMMA, 0.05, L2, CLIP, torch.device("cpu"))
    x, a, r, x2, done = batch(2, 1, B, d_s, d_a, torch.float32)
    losses, ag, cg = core.gradients(x, a, r, x2, done)
    gc, ga, logged = autograd_reference(actor, critic, x[0], a[0], r[0], x2[0], done[0])
    np.testing.assert_allclose(losses[0].numpy(), logged, rtol=1e-5, atol=1e-6)
    for mine, ref in zip(
        core_grads(core, 0, "critic", (ag, cg)) + core_grads(core, 0, "actor", (ag, cg)), gc + ga
    ):
        torch.testing.assert_close(mine, ref, rtol=1e-4, atol=1e-6)
