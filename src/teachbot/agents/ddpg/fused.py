"""The DDPG update of Algorithm 1 (Deep RL for Robotic Manipulation, §2.1.3) for S independent seeds at once, by hand.

Every network is an MLP whose weights are stacked across seeds, ``W (S, out, in)``, ``b (S, 1, out)``,
so one batched matmul (``baddbmm``/``bmm``) serves all seeds (the PureJaxRL idea, in torch); a
single agent is the case S = 1. The forward and backward passes are written out instead of going
through autograd, which lets the update:

* run the critic once on ``2B`` rows, ``[s, a]`` (critic loss) stacked on ``[s, mu(s)]`` (actor
  loss), and back-propagate both halves together; critic weight gradients come from the first half
  only, the actor's from the second half through the *pre-update* critic (as autograd with
  ``backward(inputs=...)`` did);
* write every activation and gradient into buffers allocated once per batch size (no allocation,
  hence no page faults from glibc's mmap'd large blocks, on the hot path), and record the whole
  step once per seed range and batch size as a tape of torch calls bound to those buffers and to
  precomputed views (``_Tape``), so a step is just the calls;
* compute products with a small output side (< ``SMALL`` columns) transposed, small side as rows;
* take Adam steps with torch's fused kernel and soft-update all targets with one ``_foreach_lerp_``.

Bit-identity across S: each seed's numbers do not depend on how many seeds share the call. Batched
matmuls compute each matrix with the same kernel; the one exception found (a 1-column output, where
BLAS switches to a gemv path that depends on S) is done as a multiply + row sum instead. Tested in
``tests/ddpg/test_ddpg_vec_seeds.py``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import partial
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
        self._rows: dict[tuple[int, int], StackedMLP] = {}

    @classmethod
    def from_modules(cls, modules: list[torch.nn.Sequential], tanh: bool, device: torch.device) -> StackedMLP:
        """The modules' weights, stacked (in the modules' dtype: float32, or float64 for gradient checks)."""
        lins = [[m for m in seq if isinstance(m, torch.nn.Linear)] for seq in modules]
        shapes: list[tuple[int, ...]] = []
        for lin in lins[0]:
            shapes += [tuple(lin.weight.shape), (1, lin.weight.shape[0])]
        dtype = lins[0][0].weight.dtype
        flat = torch.zeros(len(modules), _layout(shapes)[1], device=device, dtype=dtype)
        net = cls(flat, shapes, tanh)
        with torch.no_grad():
            for k, ls in enumerate(lins):
                for i, lin in enumerate(ls):
                    net.W(i)[k].copy_(lin.weight)
                    net.b(i)[k, 0].copy_(lin.bias)
        return net

    def rows(self, lo: int, hi: int) -> StackedMLP:
        """Seeds ``lo:hi`` (views: writes go to this network; made once per ``lo, hi``)."""
        if (lo, hi) == (0, self.flat.shape[0]):
            return self
        net = self._rows.get((lo, hi))
        if net is None:
            net = self._rows[(lo, hi)] = StackedMLP(self.flat[lo:hi], self.shapes, self.tanh)
        return net

    def clone(self) -> StackedMLP:
        return StackedMLP(self.flat.clone(), self.shapes, self.tanh)

    def zeros_like(self) -> StackedMLP:
        return StackedMLP(torch.zeros_like(self.flat), self.shapes, self.tanh)

    def W(self, i: int) -> torch.Tensor:
        return self.params[2 * i]

    def b(self, i: int) -> torch.Tensor:
        return self.params[2 * i + 1]


class Workspace:
    """Named buffers, allocated on first use and reused (keyed by name, shape and dtype); safe to
    call from several threads (seed groups record their tapes concurrently, see ``_Tape``)."""

    def __init__(self, device: torch.device, dtype: torch.dtype = torch.float32):
        self.device, self.dtype, self.bufs = device, dtype, {}  # type: ignore[var-annotated]
        self._lock = threading.Lock()

    def __call__(self, name: str, *shape: int, dtype: torch.dtype | None = None) -> torch.Tensor:
        dtype = dtype or self.dtype
        key = (name, shape, dtype)
        buf = self.bufs.get(key)
        if buf is None:
            with self._lock:
                buf = self.bufs.get(key)
                if buf is None:
                    buf = self.bufs[key] = torch.empty(shape, dtype=dtype, device=self.device)
        return buf


def forward(net: StackedMLP, x: torch.Tensor, ws: Workspace, tag: str) -> list[torch.Tensor]:
    """Activations ``[x, h_1, ..., h_L]`` of ``net`` on ``x (S, n, in)`` (the last is the output)."""
    ops: list[Op] = []
    acts = record_forward(ops, net, x, lambda name, *shape: ws(f"{tag}.{name}", *shape))
    for op in ops:
        op()
    return acts


Op = Callable[[], Any]
Buf = Callable[..., torch.Tensor]
SMALL = 32  # a matrix product whose output has fewer columns than this is computed transposed


def record_forward(ops: list[Op], net: StackedMLP, x: torch.Tensor, buf: Buf) -> list[torch.Tensor]:
    """Append the calls of ``net``'s forward pass on ``x (S, n, in)`` to ``ops``; returns the buffers
    that will hold the activations ``[x, h_1, ..., h_L]`` (the last is the output)."""
    acts, h = [x], x
    s, n = x.shape[0], x.shape[1]
    for i in range(net.n_layers):
        W, b = net.W(i), net.b(i)
        n_out = W.shape[1]
        if n_out == 1:
            z = buf(f"z{i}", s, n, n_out)  # a gemv would depend on S (see the module docstring)
            prod = buf(f"p{i}", s, n, W.shape[2])
            ops += [
                partial(torch.mul, h, W, out=prod),
                partial(torch.sum, prod, -1, keepdim=True, out=z),
                partial(z.add_, b),
            ]
        elif n_out < SMALL:  # z^T = W h^T + b^T: BLAS is much faster with the small side as rows
            zt = buf(f"zt{i}", s, n_out, n)
            ops.append(partial(torch.baddbmm, b.transpose(1, 2), W, h.transpose(1, 2), out=zt))
            z = zt.transpose(1, 2)
        else:
            z = buf(f"z{i}", s, n, n_out)
            ops.append(partial(torch.baddbmm, b, h, W.transpose(1, 2), out=z))
        if i < net.n_layers - 1:
            ops.append(z.relu_)
        elif net.tanh:
            ops.append(z.tanh_)
        acts.append(z)
        h = z
    return acts


def record_backward(
    ops: list[Op],
    net: StackedMLP,
    acts: list[torch.Tensor],
    g: torch.Tensor,
    grads: list[torch.Tensor] | None,
    rows: slice,
    buf: Buf,
) -> torch.Tensor:
    """Append the calls that back-propagate ``g = dL/dz_L`` (the output layer's pre-activation
    gradient, a buffer filled by earlier calls) to ``ops``.

    Weight and bias gradients (from ``rows`` of the batch only) are written into ``grads``
    (``None``: skip them). Returns the buffer of ``dL/dz_1``, the gradient at the first layer's
    output (pre-ReLU); the caller maps it to the input it needs (``g @ W_1``).
    """
    s, n = g.shape[0], g.shape[1]
    for i in reversed(range(net.n_layers)):
        W, h = net.W(i), acts[i]
        n_out, n_in = W.shape[1], W.shape[2]
        if grads is not None:
            gw, gb = grads[2 * i], grads[2 * i + 1]
            g_r, h_r = g[:, rows], h[:, rows]
            if n_out == 1:
                prod = buf(f"gp{i}", s, h_r.shape[1], n_in)
                ops += [
                    partial(torch.mul, g_r, h_r, out=prod),
                    partial(torch.sum, prod, 1, keepdim=True, out=gw),
                ]
            elif n_in < SMALL:  # (dL/dW)^T = h^T g, small side as rows (see record_forward)
                gwt = buf(f"gwt{i}", s, n_in, n_out)
                ops += [
                    partial(torch.bmm, h_r.transpose(1, 2), g_r, out=gwt),
                    partial(gw.copy_, gwt.transpose(1, 2)),
                ]
            else:
                ops.append(partial(torch.bmm, g_r.transpose(1, 2), h_r, out=gw))
            ops.append(partial(torch.sum, g_r, 1, keepdim=True, out=gb))
        if i == 0:
            return g
        gn = buf(f"g{i}", s, n, n_in)
        ops.append(partial(torch.mul if n_out == 1 else torch.bmm, g, W, out=gn))
        # ReLU backward in place: h = relu(z) is <= 0 exactly where z <= 0
        ops.append(partial(torch.ops.aten.threshold_backward.grad_input, gn, h, 0.0, grad_input=gn))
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
        self._lists: dict[tuple[int, int], tuple[list[torch.Tensor], ...]] = {}

    def lists(self, lo: int, hi: int) -> tuple[list[torch.Tensor], ...]:
        """(params, grads, exp_avg, exp_avg_sq, steps) of seeds ``lo:hi``, one tensor per seed."""
        out = self._lists.get((lo, hi))
        if out is None:
            ks = range(lo, hi)
            out = self._lists[(lo, hi)] = tuple(
                [x.flat[k] for k in ks] for x in (self.net, self.grads, self.m, self.v)
            ) + ([self.steps[k] for k in ks],)
        return out

    def step(self, lo: int = 0, hi: int | None = None) -> None:
        """One Adam step for seeds ``lo:hi``."""
        adam_step([self], lo, self.net.flat.shape[0] if hi is None else hi)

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


def adam_step(opts: list[Adam], lo: int, hi: int) -> None:
    """One Adam step of seeds ``lo:hi`` for every optimiser in ``opts`` (one fused call when they
    share a learning rate: the kernel treats each tensor on its own, so the numbers are the same)."""
    groups: dict[float, list[tuple[list[torch.Tensor], ...]]] = {}
    for opt in opts:
        groups.setdefault(opt.lr, []).append(opt.lists(lo, hi))
    fused = all(opt._fused for opt in opts)
    for lr, ls in groups.items():
        p, g, m, v, steps = ([t for lst in ls for t in lst[j]] for j in range(5))
        torch._foreach_add_(steps, 1)
        if fused:
            torch._fused_adam_(
                p,
                g,
                m,
                v,
                [],
                steps,
                lr=lr,
                beta1=BETAS[0],
                beta2=BETAS[1],
                weight_decay=0.0,
                eps=ADAM_EPS,
                amsgrad=False,
                maximize=False,
            )
            continue
        for pk, gk, mk, vk, sk in zip(p, g, m, v, steps):  # fallback: Kingma & Ba, Algorithm 1
            t = float(sk)
            mk.lerp_(gk, 1 - BETAS[0])
            vk.mul_(BETAS[1]).addcmul_(gk, gk, value=1 - BETAS[1])
            denom = (vk / (1 - BETAS[1] ** t)).sqrt_().add_(ADAM_EPS)
            pk.addcdiv_(mk, denom, value=-lr / (1 - BETAS[0] ** t))


class _Tape:
    """One gradient step of seeds ``lo:hi`` on batches of ``B``, recorded once as a list of torch
    calls on fixed tensors (every view, transpose and buffer made here, none on the hot path).

    ``grad_ops`` fill the gradient buffers and ``losses``; ``step_ops`` are the Adam steps. Buffers
    are rows ``lo:hi`` of ones sized for all seeds, shared by the tapes of one B: tapes of disjoint
    seed ranges touch disjoint memory (parameters, gradients, Adam moments and buffers alike), so
    they may run at the same time in different threads (``DDPGCore.update`` of seed groups)."""

    def __init__(self, core: DDPGCore, lo: int, hi: int, B: int):
        ws = core.ws
        d_a = core.d_a
        d_s = core.actor.W(0).shape[2]
        d_c = d_s + d_a

        def buf(name: str, *shape: int) -> torch.Tensor:
            return ws(f"{B}.{name}", core.S, *shape)[lo:hi]

        def bufs(tag: str) -> Buf:  # for record_*: their shapes start with the seed count
            return lambda name, s, *shape: buf(f"{tag}.{name}", *shape)

        A, C = core.actor.rows(lo, hi), core.critic.rows(lo, hi)
        At, Ct = core.actor_t.rows(lo, hi), core.critic_t.rows(lo, hi)
        Ag, Cg = core.actor_opt.grads.rows(lo, hi), core.critic_opt.grads.rows(lo, hi)
        ops: list[Op] = []
        # inputs: the critic's rows [s, a; s, mu(s)] and [s', mu'(s')]; x and x2 are views into them
        xc, xc2 = buf("xc", 2 * B, d_c), buf("xc2", B, d_c)
        r, done = buf("r", B), buf("done", B)
        x, x2 = xc[:, :B, :d_s], xc2[..., :d_s]
        self.inputs = (x, xc[:, :B, d_s:], r, x2, done)
        self.x_again = xc[:, B:, :d_s]
        # y = r + gamma (1 - done) Q'(s', mu'(s')), clipped (DDPGLosses.target)
        pi2 = record_forward(ops, At, x2, bufs("ta"))[-1]
        ops.append(partial(xc2[..., d_s:].copy_, pi2))
        q2 = record_forward(ops, Ct, xc2, bufs("tc"))[-1][..., 0]
        y = buf("y", B)
        ops += [
            partial(torch.mul, done, -1.0, out=y),
            partial(y.add_, 1.0),
            partial(y.mul_, core.gamma),
            partial(y.mul_, q2),
            partial(y.add_, r),
        ]
        if core.clip is not None:
            ops.append(partial(y.clamp_, core.clip[0], core.clip[1]))
        # the critic on [s, a] (rows :B) and [s, mu(s)] (rows B:) in one pass
        acts_a = record_forward(ops, A, x, bufs("a"))
        pi = acts_a[-1]
        ops.append(partial(xc[:, B:, d_s:].copy_, pi))
        acts_c = record_forward(ops, C, xc, bufs("c"))
        q = acts_c[-1][..., 0]  # (S, 2B)
        err, pi_sq = buf("err", B), buf("pi_sq", B, d_a)
        losses, m1, m2 = buf("losses", 3), buf("m1"), buf("m2")
        # losses: critic mean((q - y)^2), actor lambda mean(pi^2) - mean(q_pi), mean Q(s, a)
        gq = buf("gq", 2 * B, 1)
        gq[:, B:].fill_(-1.0 / B)  # dL/dq of the actor rows (-mean(q_pi)) is a constant
        ops += [
            partial(torch.sub, q[:, :B], y, out=err),  # Q - y
            partial(torch.mul, pi, pi, out=pi_sq),
            partial(torch.mul, err, 2.0 / B, out=gq[:, :B, 0]),  # dL/dq of the critic rows
            partial(torch.mul, err, err, out=y),  # y is free now
            partial(torch.mean, y, 1, out=losses[:, 0]),
            partial(torch.mean, pi_sq, (1, 2), out=m1),
            partial(torch.mean, q[:, B:], 1, out=m2),
            partial(m1.mul_, core.action_l2),
            partial(torch.sub, m1, m2, out=losses[:, 1]),
            partial(torch.mean, q[:, :B], 1, out=losses[:, 2]),
        ]
        self.losses = losses
        g1 = record_backward(ops, C, acts_c, gq, Cg.params, slice(0, B), bufs("c"))
        # dL/dpi = (dL/dz_1 of the actor rows) @ W_1[:, :, d_s:] + 2 lambda pi / (B d_a), through tanh
        gpi_t = buf("gpi_t", d_a, B)  # (dL/dpi)^T: small side as rows (see record_forward)
        gpi = gpi_t.transpose(1, 2)
        ops += [
            partial(torch.bmm, C.W(0)[:, :, d_s:].transpose(1, 2), g1[:, B:].transpose(1, 2), out=gpi_t),
            partial(gpi.add_, pi, alpha=2.0 * core.action_l2 / (B * d_a)),
            partial(pi_sq.neg_),
            partial(pi_sq.add_, 1.0),
            partial(gpi.mul_, pi_sq),
        ]
        record_backward(ops, A, acts_a, gpi, Ag.params, slice(0, B), bufs("a"))
        self.grad_ops = ops
        self.step_ops: list[Op] = [partial(adam_step, [core.critic_opt, core.actor_opt], lo, hi)]

    def load(
        self, x: torch.Tensor, a: torch.Tensor, r: torch.Tensor, x2: torch.Tensor, done: torch.Tensor
    ) -> None:
        for dst, src in zip(self.inputs, (x, a, r, x2, done)):
            dst.copy_(src)
        self.x_again.copy_(x)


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
        self.ws = Workspace(device, self.actor.flat.dtype)
        self._tapes: dict[tuple[int, int, int], _Tape] = {}
        self._soft: dict[tuple[int, int], tuple[list[torch.Tensor], list[torch.Tensor]]] = {}

    def act(self, x: torch.Tensor, lo: int = 0, hi: int | None = None) -> torch.Tensor:
        """mu(s) in [-1, 1] of seeds ``lo:hi`` for x (hi - lo, n, d_s); a workspace buffer (copy to keep)."""
        hi = self.S if hi is None else hi
        with torch.no_grad():
            return forward(self.actor.rows(lo, hi), x, self.ws, "act")[-1]

    def _tape(self, x: torch.Tensor, lo: int, hi: int | None) -> _Tape:
        hi = self.S if hi is None else hi
        if x.shape[0] != hi - lo:
            raise ValueError(f"a batch for {x.shape[0]} seeds, but seeds {lo}:{hi} asked for")
        key = (lo, hi, x.shape[1])
        tape = self._tapes.get(key)
        if tape is None:
            tape = self._tapes[key] = _Tape(self, lo, hi, x.shape[1])
        return tape

    def gradients(
        self,
        x: torch.Tensor,
        a: torch.Tensor,
        r: torch.Tensor,
        x2: torch.Tensor,
        done: torch.Tensor,
        lo: int = 0,
        hi: int | None = None,
    ) -> tuple[torch.Tensor, StackedMLP, StackedMLP]:
        """The gradients of one step without taking it: (losses (n, 3), actor grads, critic grads),
        buffers that the next call overwrites (for tests and checks of the hand-written backward)."""
        tape = self._tape(x, lo, hi)
        hi = self.S if hi is None else hi
        with torch.no_grad():
            tape.load(x, a, r, x2, done)
            for op in tape.grad_ops:
                op()
        return tape.losses, self.actor_opt.grads.rows(lo, hi), self.critic_opt.grads.rows(lo, hi)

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
        tape = self._tape(x, lo, hi)
        with torch.no_grad():
            tape.load(x, a, r, x2, done)
            for op in tape.grad_ops:
                op()
            for op in tape.step_ops:
                op()
            return tape.losses.clone()

    def soft_update(self, lo: int = 0, hi: int | None = None) -> None:
        """theta' <- tau theta + (1 - tau) theta' for all targets of seeds ``lo:hi`` in one fused call."""
        hi = self.S if hi is None else hi
        lists = self._soft.get((lo, hi))
        if lists is None:
            lists = self._soft[(lo, hi)] = (
                [self.actor_t.flat[lo:hi], self.critic_t.flat[lo:hi]],
                [self.actor.flat[lo:hi], self.critic.flat[lo:hi]],
            )
        with torch.no_grad():
            torch._foreach_lerp_(lists[0], lists[1], self.tau)
