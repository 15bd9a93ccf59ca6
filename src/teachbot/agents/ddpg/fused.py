"""The DDPG update of Algorithm 1 (seed 001, §2.1.3) for S independent seeds at once, by hand.

Every network is an MLP whose weights are stacked across seeds, ``W (S, out, in)``, ``b (S, 1, out)``,
so one batched matmul (``baddbmm``/``bmm``) serves all seeds (the PureJaxRL idea, in torch); a
single agent is the case S = 1. The forward and backward passes are written out instead of going
through autograd, which lets the update:

* run the critic once on ``2B`` rows, ``[s, a]`` (critic loss) stacked on ``[s, mu(s)]`` (actor
  loss), and back-propagate both halves together; critic weight gradients come from the first half
  only, the actor's from the second half through the *pre-update* critic (as autograd with
  ``backward(inputs=...)`` did);
* write every activation and gradient into buffers allocated once per batch size (no allocation,
  hence no page faults from glibc's mmap'd large blocks, on the hot path);
* take Adam steps with torch's fused kernel and soft-update all targets with one ``_foreach_lerp_``.

Bit-identity across S: each seed's numbers do not depend on how many seeds share the call. Batched
matmuls compute each matrix with the same kernel; the one exception found (a 1-column output, where
BLAS switches to a gemv path that depends on S) is done as a multiply + row sum instead. Tested in
``tests/ddpg/test_ddpg_vec_seeds.py``.
"""

from __future__ import annotations

from typing import Any

import torch

BETAS, ADAM_EPS = (0.9, 0.999), 1e-8  # torch.optim.Adam's defaults (what the agent used before)


ALIGN = 64  # floats: every tensor starts, and every seed's block ends, on a multiple of this


def _layout(shapes: list[tuple[int, ...]]) -> tuple[list[int], int]:
    """Offsets of ``shapes`` packed into one row, each aligned to ALIGN; and the padded row length."""
    offs, n = [], 0
    for sh in shapes:
        offs.append(n)
        size = int(torch.Size(sh).numel())
        n += -(-size // ALIGN) * ALIGN
    return offs, n


def flat_views(flat: torch.Tensor, shapes: list[tuple[int, ...]]) -> list[torch.Tensor]:
    """Views ``(S, *shape)`` into the rows of ``flat (S, P)``."""
    offs, _ = _layout(shapes)
    S = flat.shape[0]
    return [flat[:, o : o + int(torch.Size(sh).numel())].view(S, *sh) for o, sh in zip(offs, shapes)]


class StackedMLP:
    """Parameters of S MLPs (ReLU hidden layers, optional tanh output) in one ``flat (S, P)`` tensor.

    Layer i is ``W(i) (S, out, in)`` and ``b(i) (S, 1, out)``, views into ``flat``. One flat tensor
    per network lets Adam and the soft update run as one call, and its padding keeps every seed's
    block a multiple of the SIMD width, so elementwise kernels treat each seed's numbers alike
    whatever S is (an unpadded tail would go through a scalar path for S = 1 only)."""

    def __init__(self, flat: torch.Tensor, shapes: list[tuple[int, ...]], tanh: bool):
        self.flat, self.shapes, self.tanh = flat, shapes, tanh
        self.params = flat_views(flat, shapes)
        self.n_layers = len(shapes) // 2

    @classmethod
    def from_modules(cls, modules: list[torch.nn.Sequential], tanh: bool, device: torch.device) -> StackedMLP:
        lins = [[m for m in seq if isinstance(m, torch.nn.Linear)] for seq in modules]
        shapes: list[tuple[int, ...]] = []
        for lin in lins[0]:
            shapes += [tuple(lin.weight.shape), (1, lin.weight.shape[0])]
        flat = torch.zeros(len(modules), _layout(shapes)[1], device=device)
        net = cls(flat, shapes, tanh)
        with torch.no_grad():
            for k, ls in enumerate(lins):
                for i, lin in enumerate(ls):
                    net.W(i)[k].copy_(lin.weight)
                    net.b(i)[k, 0].copy_(lin.bias)
        return net

    def rows(self, lo: int, hi: int) -> StackedMLP:
        """Seeds ``lo:hi`` (views: writes go to this network)."""
        return StackedMLP(self.flat[lo:hi], self.shapes, self.tanh)

    def clone(self) -> StackedMLP:
        return StackedMLP(self.flat.clone(), self.shapes, self.tanh)

    def zeros_like(self) -> StackedMLP:
        return StackedMLP(torch.zeros_like(self.flat), self.shapes, self.tanh)

    def W(self, i: int) -> torch.Tensor:
        return self.params[2 * i]

    def b(self, i: int) -> torch.Tensor:
        return self.params[2 * i + 1]


class Workspace:
    """Named buffers, allocated on first use and reused (keyed by name and shape)."""

    def __init__(self, device: torch.device):
        self.device, self.bufs = device, {}  # type: ignore[var-annotated]

    def __call__(self, name: str, *shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        key = (name, shape, dtype)
        buf = self.bufs.get(key)
        if buf is None:
            buf = self.bufs[key] = torch.empty(shape, dtype=dtype, device=self.device)
        return buf


def forward(net: StackedMLP, x: torch.Tensor, ws: Workspace, tag: str) -> list[torch.Tensor]:
    """Activations ``[x, h_1, ..., h_L]`` of ``net`` on ``x (S, n, in)`` (the last is the output)."""
    acts = [x]
    h = x
    s, n = x.shape[0], x.shape[1]
    for i in range(net.n_layers):
        W, b = net.W(i), net.b(i)
        n_out = W.shape[1]
        z = ws(f"{tag}.z{i}", s, n, n_out)
        if n_out == 1:  # a gemv would depend on S (see the module docstring)
            prod = ws(f"{tag}.p{i}", s, n, W.shape[2])
            torch.mul(h, W, out=prod)
            torch.sum(prod, -1, keepdim=True, out=z)
            z.add_(b)
        else:
            torch.baddbmm(b, h, W.transpose(1, 2), out=z)
        if i < net.n_layers - 1:
            z.relu_()
        elif net.tanh:
            z.tanh_()
        acts.append(z)
        h = z
    return acts


def backward(
    net: StackedMLP,
    acts: list[torch.Tensor],
    g: torch.Tensor,
    grads: list[torch.Tensor] | None,
    rows: slice,
    ws: Workspace,
    tag: str,
) -> torch.Tensor:
    """Back-propagate ``g = dL/dz_L`` (pre-activation gradient of the output layer).

    Weight and bias gradients (from ``rows`` of the batch only) are written into ``grads``
    (``None``: skip them). Returns ``dL/dz_1``, the gradient at the first layer's output
    (pre-ReLU); the caller maps it to the input it needs (``g @ W_1``).
    """
    s, n = g.shape[0], g.shape[1]
    for i in reversed(range(net.n_layers)):
        W, h = net.W(i), acts[i]
        n_out, n_in = W.shape[1], W.shape[2]
        if grads is not None:
            gw, gb = grads[2 * i], grads[2 * i + 1]
            g_r, h_r = g[:, rows], h[:, rows]
            if n_out == 1:
                prod = ws(f"{tag}.gp{i}", s, h_r.shape[1], n_in)
                torch.mul(g_r, h_r, out=prod)
                torch.sum(prod, 1, keepdim=True, out=gw)
            else:
                torch.bmm(g_r.transpose(1, 2), h_r, out=gw)
            torch.sum(g_r, 1, keepdim=True, out=gb)
        if i == 0:
            return g
        gn = ws(f"{tag}.g{i}", s, n, n_in)
        if n_out == 1:
            torch.mul(g, W, out=gn)
        else:
            torch.bmm(g, W, out=gn)
        # ReLU backward in place: h = relu(z) is <= 0 exactly where z <= 0
        torch.ops.aten.threshold_backward.grad_input(gn, h, 0.0, grad_input=gn)
        g = gn
    return g


class Adam:
    """torch.optim.Adam (betas 0.9/0.999, eps 1e-8) on a network's flat parameters, fused kernel.

    Adam is elementwise, so on stacked parameters it is S independent Adams; each seed's row is its
    own tensor in the fused call, with its own step count (seeds may skip update rounds apart).
    ``grads`` has the network's layout (``grads.params[i]`` is the gradient of ``net.params[i]``);
    its padding stays 0, so the padding of the parameters stays 0 too."""

    def __init__(self, net: StackedMLP, lr: float):
        self.net, self.lr = net, float(lr)
        self.grads = net.zeros_like()
        self.m, self.v = net.zeros_like(), net.zeros_like()
        S, dev = net.flat.shape[0], net.flat.device
        self.steps = [torch.zeros((), dtype=torch.float32, device=dev) for _ in range(S)]
        self._fused = hasattr(torch, "_fused_adam_")

    def step(self, lo: int = 0, hi: int | None = None) -> None:
        """One Adam step for seeds ``lo:hi``."""
        ks = range(lo, self.net.flat.shape[0] if hi is None else hi)
        p = [self.net.flat[k] for k in ks]
        g, m, v = [self.grads.flat[k] for k in ks], [self.m.flat[k] for k in ks], [self.v.flat[k] for k in ks]
        steps = [self.steps[k] for k in ks]
        torch._foreach_add_(steps, 1)
        if self._fused:
            torch._fused_adam_(
                p,
                g,
                m,
                v,
                [],
                steps,
                lr=self.lr,
                beta1=BETAS[0],
                beta2=BETAS[1],
                weight_decay=0.0,
                eps=ADAM_EPS,
                amsgrad=False,
                maximize=False,
            )
            return
        for pk, gk, mk, vk, sk in zip(p, g, m, v, steps):  # fallback: Kingma & Ba, Algorithm 1
            t = float(sk)
            mk.lerp_(gk, 1 - BETAS[0])
            vk.mul_(BETAS[1]).addcmul_(gk, gk, value=1 - BETAS[1])
            denom = (vk / (1 - BETAS[1] ** t)).sqrt_().add_(ADAM_EPS)
            pk.addcdiv_(mk, denom, value=-self.lr / (1 - BETAS[0] ** t))

    def seed_state(self, k: int) -> dict[str, Any]:
        """Seed ``k``'s moments and step count (weights-only safe CPU tensors)."""
        return {
            "step": float(self.steps[k]),
            "exp_avg": [x[k].clone().cpu() for x in self.m.params],
            "exp_avg_sq": [x[k].clone().cpu() for x in self.v.params],
        }

    def load_seed_state(self, k: int, state: dict[str, Any]) -> None:
        if "state" in state:  # a torch.optim.Adam state dict (checkpoints before the fused update)
            st = state["state"]
            n = len(self.net.params)
            state = {
                "step": float(st[0]["step"]) if st else 0.0,
                "exp_avg": [st[i]["exp_avg"] for i in range(n)] if st else None,
                "exp_avg_sq": [st[i]["exp_avg_sq"] for i in range(n)] if st else None,
            }
        self.steps[k].fill_(float(state["step"]))
        if state["exp_avg"] is None:
            self.m.flat[k].zero_()
            self.v.flat[k].zero_()
            return
        for m, v, m1, v1 in zip(self.m.params, self.v.params, state["exp_avg"], state["exp_avg_sq"]):
            m[k].copy_(m1.reshape(m[k].shape))
            v[k].copy_(v1.reshape(v[k].shape))


class DDPGCore:
    """Actor, critic, their targets and Adams for S seeds; ``update`` is one step for every seed."""

    def __init__(
        self,
        actors: list[torch.nn.Sequential],
        critics: list[torch.nn.Sequential],
        actor_lr: float,
        critic_lr: float,
        gamma: float,
        tau: float,
        action_l2: float,
        clip: tuple[float, float] | None,
        device: torch.device,
    ):
        self.device, self.S = device, len(actors)
        self.actor = StackedMLP.from_modules(actors, True, device)
        self.critic = StackedMLP.from_modules(critics, False, device)
        self.actor_t, self.critic_t = self.actor.clone(), self.critic.clone()
        self.actor_opt, self.critic_opt = Adam(self.actor, actor_lr), Adam(self.critic, critic_lr)
        self.gamma, self.tau, self.action_l2, self.clip = gamma, tau, action_l2, clip
        self.d_a = self.actor.W(self.actor.n_layers - 1).shape[1]
        self.ws = Workspace(device)

    def act(self, x: torch.Tensor, lo: int = 0, hi: int | None = None) -> torch.Tensor:
        """mu(s) in [-1, 1] of seeds ``lo:hi`` for x (hi - lo, n, d_s); a workspace buffer (copy to keep)."""
        hi = self.S if hi is None else hi
        with torch.no_grad():
            return forward(self.actor.rows(lo, hi), x, self.ws, "act")[-1]

    def update(
        self,
        x: torch.Tensor,
        a: torch.Tensor,
        r: torch.Tensor,
        x2: torch.Tensor,
        done: torch.Tensor,
        lo: int = 0,
        hi: int | None = None,
    ) -> torch.Tensor:
        """One gradient step of critic and actor for seeds ``lo:hi`` (default all); x, x2 (n, B, d_s),
        a (n, B, d_a) in [-1, 1], r, done (n, B) with n = hi - lo. Returns (n, 3): critic loss, actor
        loss, mean Q(s, a)."""
        hi = self.S if hi is None else hi
        if x.shape[0] != hi - lo:
            raise ValueError(f"a batch for {x.shape[0]} seeds, but seeds {lo}:{hi} asked for")
        with torch.no_grad():
            out = self._update(
                self.actor.rows(lo, hi),
                self.critic.rows(lo, hi),
                self.actor_t.rows(lo, hi),
                self.critic_t.rows(lo, hi),
                self.actor_opt.grads.rows(lo, hi),
                self.critic_opt.grads.rows(lo, hi),
                x,
                a,
                r,
                x2,
                done,
            )
            self.critic_opt.step(lo, hi)
            self.actor_opt.step(lo, hi)
        return out

    def _update(
        self,
        actor: StackedMLP,
        critic: StackedMLP,
        actor_t: StackedMLP,
        critic_t: StackedMLP,
        actor_g: StackedMLP,
        critic_g: StackedMLP,
        x: torch.Tensor,
        a: torch.Tensor,
        r: torch.Tensor,
        x2: torch.Tensor,
        done: torch.Tensor,
    ) -> torch.Tensor:
        ws, S, B, d_s = self.ws, x.shape[0], x.shape[1], x.shape[2]
        d_a = self.d_a
        # y = r + gamma (1 - done) Q'(s', mu'(s')), clipped (DDPGLosses.target)
        pi2 = forward(actor_t, x2, ws, "ta")[-1]
        xc2 = ws("xc2", S, B, d_s + d_a)
        xc2[..., :d_s] = x2
        xc2[..., d_s:] = pi2
        q2 = forward(critic_t, xc2, ws, "tc")[-1][..., 0]
        y = ws("y", S, B)
        torch.mul(done, -1.0, out=y)
        y.add_(1.0).mul_(self.gamma).mul_(q2).add_(r)
        if self.clip is not None:
            y.clamp_(self.clip[0], self.clip[1])
        # critic on [s, a] (rows :B) and [s, mu(s)] (rows B:) in one pass
        acts_a = forward(actor, x, ws, "a")
        pi = acts_a[-1]
        xc = ws("xc", S, 2 * B, d_s + d_a)
        xc[:, :B, :d_s] = x
        xc[:, B:, :d_s] = x
        xc[:, :B, d_s:] = a
        xc[:, B:, d_s:] = pi
        acts_c = forward(critic, xc, ws, "c")
        q = acts_c[-1][..., 0]  # (S, 2B)
        err = ws("err", S, B)
        torch.sub(q[:, :B], y, out=err)  # Q - y
        pi_sq = pi.square()
        out = torch.stack(
            [
                err.square().mean(1),
                self.action_l2 * pi_sq.mean((1, 2)) - q[:, B:].mean(1),
                q[:, :B].mean(1),
            ],
            1,
        )
        # dL/dq: critic loss mean((y - q)^2) -> 2 (q - y) / B; actor loss -mean(q_pi) -> -1 / B
        gq = ws("gq", S, 2 * B, 1)
        torch.mul(err, 2.0 / B, out=gq[:, :B, 0])
        gq[:, B:].fill_(-1.0 / B)
        g1 = backward(critic, acts_c, gq, critic_g.params, slice(0, B), ws, "c")
        # dL/dpi = (dL/dz_1 of the actor rows) @ W_1[:, :, d_s:] + 2 lambda pi / (B d_a)
        gpi = ws("gpi", S, B, d_a)
        torch.bmm(g1[:, B:], critic.W(0)[:, :, d_s:], out=gpi)
        gpi.add_(pi, alpha=2.0 * self.action_l2 / (B * d_a))
        gpi.mul_(pi_sq.neg_().add_(1.0))  # through tanh
        backward(actor, acts_a, gpi, actor_g.params, slice(0, B), ws, "a")
        return out

    def soft_update(self, lo: int = 0, hi: int | None = None) -> None:
        """theta' <- tau theta + (1 - tau) theta' for all targets of seeds ``lo:hi`` in one fused call."""
        hi = self.S if hi is None else hi
        with torch.no_grad():
            torch._foreach_lerp_(
                [self.actor_t.flat[lo:hi], self.critic_t.flat[lo:hi]],
                [self.actor.flat[lo:hi], self.critic.flat[lo:hi]],
                self.tau,
            )
