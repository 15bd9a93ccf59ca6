"""The transition model: an ensemble of probabilistic networks (Teaching Real Robots §2.5, "Ensemble neural
network"; PETS, Chua et al. 2018, §4.1).

Each of the E members is a swish MLP (default 4 hidden layers of 200) that outputs a diagonal
Gaussian ``N(mu, exp(logvar))`` over the normalised *change* of the state (plus the reward when the
agent has no cost function). All members live in one set of batched weight tensors ``(E, in, out)``
and are evaluated with a single ``torch.baddbmm`` per layer, so there is no Python loop over
members anywhere.

Training (:func:`fit_ensemble`) follows PETS:

* loss per member = Gaussian NLL ``mean((mu - y)^2 exp(-logvar) + logvar)`` on its own bootstrap
  resample of the data, plus ``0.01 (sum max_logvar - sum min_logvar)`` and per-layer weight decay
  (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4 for the 5 weight matrices, as PETS' reacher model);
* the log-variance is softly bounded by learned ``max_logvar``/``min_logvar`` (PETS eq. in App. A.1):
  ``lv = max - softplus(max - lv); lv = min + softplus(lv - min)``;
* inputs and outputs are normalised with the training set's mean/std;
* a hold-out split gives each member's validation MSE; training stops early when no member has
  improved by more than 1 % for ``patience`` epochs, and each member keeps its best weights;
* the ``num_elites`` members with the lowest hold-out MSE are the elites the planner uses.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch.nn import functional as F

#: PETS' per-layer weight decay for its 4x200 model (input layer, 3 hidden, output layer)
PETS_WEIGHT_DECAY = (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4)


class FoldedModel(NamedTuple):
    """A no-grad snapshot of the elite members for planning, normalisation folded into the weights.

    weights[l]: (E', in_l, out_l), biases[l]: (E', 1, out_l). The first layer takes *raw* inputs
    (``W' = W / std_in``); the last layer emits raw ``mean`` in its first ``out`` columns and the
    normalised log-variance in the next ``out``, which :meth:`ProbabilisticEnsemble.bound_logvar`
    bounds and ``logvar_shift`` (``2 log std_out``) converts to raw units. The last layer is
    zero-padded to a multiple of :data:`OUT_PAD` columns, never read (planner speed: 2 x 11 = 22
    columns cost ~1.3x the time of 24 in MKL's bmm on these CPUs; each column's dot products are
    unchanged, so the outputs are bit-identical, as tests/pets/test_pets_planner_speed.py checks).

    ``onednn`` (set by :func:`with_onednn`, the agent's default on a CPU) holds each member's layers
    packed for oneDNN, built from ``weights``/``biases`` once: call :func:`with_onednn` again after
    changing them.
    """

    weights: list[Tensor]
    biases: list[Tensor]
    max_logvar: Tensor
    min_logvar: Tensor
    logvar_shift: Tensor
    #: oneDNN-packed copies of the weights for the CPU forward (:func:`with_onednn`); None: bmm
    onednn: OneDNNLayers | None = None

    @property
    def members(self) -> int:
        return int(self.weights[0].shape[0])

    def flops_per_input(self) -> int:
        """Multiply-add FLOPs (2 per MAC) of one member on one input row (padding not counted)."""
        widths = [w.shape[2] for w in self.weights[:-1]] + [2 * self.max_logvar.shape[0]]
        return int(sum(2 * w.shape[1] * n for w, n in zip(self.weights, widths)))


#: the planning snapshot's last layer is zero-padded to a multiple of this many columns (FoldedModel)
OUT_PAD = 8


def _swish(x: Tensor) -> Tensor:
    return F.silu(x, inplace=True)


def bound_logvar(lv: Tensor, max_lv: Tensor, min_lv: Tensor) -> Tensor:
    """PETS' soft bounds: smooth, differentiable clamps into ``(min_lv, max_lv)``."""
    lv = max_lv - F.softplus(max_lv - lv)
    return min_lv + F.softplus(lv - min_lv)


class ProbabilisticEnsemble(nn.Module):
    """E probabilistic MLPs ``(E, B, in) -> mean, logvar (E, B, out)`` in batched weight tensors."""

    in_mean: Tensor
    in_std: Tensor
    out_mean: Tensor
    out_std: Tensor
    elites: Tensor

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        members: int = 5,
        hidden: int = 200,
        layers: int = 4,
        num_elites: int | None = None,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        if members < 1 or layers < 1 or hidden < 1:
            raise ValueError(f"members={members}, layers={layers}, hidden={hidden}: must all be >= 1")
        self.in_dim, self.out_dim, self.members = in_dim, out_dim, members
        self.num_elites = members if num_elites is None else num_elites
        if not 1 <= self.num_elites <= members:
            raise ValueError(f"num_elites={num_elites}: must be in [1, members={members}]")
        sizes = [in_dim] + [hidden] * layers + [2 * out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            # truncated-normal init with std 1/(2 sqrt(fan_in)), as PETS
            w = torch.empty(members, fan_in, fan_out)
            nn.init.trunc_normal_(
                w,
                std=1.0 / (2.0 * math.sqrt(fan_in)),
                a=-2.0 / (2.0 * math.sqrt(fan_in)),
                b=2.0 / (2.0 * math.sqrt(fan_in)),
                generator=generator,
            )
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(members, 1, fan_out)))
        self.max_logvar = nn.Parameter(torch.full((out_dim,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((out_dim,), -10.0))
        self.register_buffer("in_mean", torch.zeros(in_dim))
        self.register_buffer("in_std", torch.ones(in_dim))
        self.register_buffer("out_mean", torch.zeros(out_dim))
        self.register_buffer("out_std", torch.ones(out_dim))
        self.register_buffer("elites", torch.arange(self.num_elites))

    # -- normalisation ---------------------------------------------------------------------------
    def fit_normaliser(self, inputs: Tensor, targets: Tensor) -> None:
        """Set input/output mean and std from data (std floored at 1e-6 for constant columns)."""
        self.in_mean.copy_(inputs.mean(0))
        self.in_std.copy_(inputs.std(0, unbiased=False).clamp_min(1e-6))
        self.out_mean.copy_(targets.mean(0))
        self.out_std.copy_(targets.std(0, unbiased=False).clamp_min(1e-6))

    # -- forward -----------------------------------------------------------------------------------
    def forward_normed(self, xn: Tensor) -> tuple[Tensor, Tensor]:
        """Normalised inputs (E, B, in) -> normalised (mean, bounded logvar), each (E, B, out)."""
        h = xn
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = F.silu(h)
        mean, lv = h.split(self.out_dim, dim=-1)
        return mean, bound_logvar(lv, self.max_logvar, self.min_logvar)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Raw inputs (E, B, in) -> raw (mean, logvar) of the target, each (E, B, out)."""
        mean_n, lv_n = self.forward_normed((x - self.in_mean) / self.in_std)
        return mean_n * self.out_std + self.out_mean, lv_n + 2.0 * torch.log(self.out_std)

    def loss(self, xn: Tensor, yn: Tensor, weight_decay: tuple[float, ...] = PETS_WEIGHT_DECAY) -> Tensor:
        """PETS loss on normalised (E, B, in) inputs and (E, B, out) targets, summed over members."""
        mean, lv = self.forward_normed(xn)
        nll = ((mean - yn) ** 2 * torch.exp(-lv) + lv).mean(dim=(1, 2)).sum()
        reg = 0.01 * (self.max_logvar.sum() - self.min_logvar.sum())
        decay = sum(
            wd * 0.5 * (w**2).sum() for wd, w in zip(_decays(weight_decay, len(self.weights)), self.weights)
        )
        return nll + reg + decay

    @torch.no_grad()
    def folded(self, elites_only: bool = True) -> FoldedModel:
        """The planning snapshot: elite members, normalisation folded into first/last layer."""
        idx = self.elites if elites_only else torch.arange(self.members, device=self.elites.device)
        ws = [w.detach()[idx].clone() for w in self.weights]
        bs = [b.detach()[idx].clone() for b in self.biases]
        # first layer on raw x: ((x - m) / s) W + b = x (W / s) + (b - (m / s) W)
        w0 = ws[0] / self.in_std[None, :, None]
        bs[0] = bs[0] - (self.in_mean / self.in_std)[None, None, :] @ ws[0]
        ws[0] = w0
        # last layer: mean columns to raw units (the logvar columns stay normalised: bounded first)
        o = self.out_dim
        ws[-1][..., :o] *= self.out_std
        bs[-1][..., :o] = bs[-1][..., :o] * self.out_std + self.out_mean
        pad = -(2 * o) % OUT_PAD  # zero columns (FoldedModel docstring)
        if pad:
            ws[-1] = F.pad(ws[-1], (0, pad))
            bs[-1] = F.pad(bs[-1], (0, pad))
        return FoldedModel(
            [w.contiguous() for w in ws],
            [b.contiguous() for b in bs],
            self.max_logvar.detach().clone(),
            self.min_logvar.detach().clone(),
            2.0 * torch.log(self.out_std).clone(),
        )


def _decays(wd: tuple[float, ...], n: int) -> tuple[float, ...]:
    """PETS' decays for a 5-matrix net; other depths reuse the last value (or zeros if none given)."""
    if not wd:
        return (0.0,) * n
    return tuple(wd[i] if i < len(wd) else wd[-1] for i in range(n))


#: rows per block of the planner's forward: (E, 256, 200) float32 activations are 1 MB, so a block's
#: matmul output, bias add and swish stay in the core's L2 cache instead of streaming 6 MB tensors
FORWARD_BLOCK = 256
_BUFFERS: dict[tuple[object, ...], Tensor] = {}


def _buffer(tag: int, shape: tuple[int, ...], like: Tensor) -> Tensor:
    """A reused scratch tensor (no allocation, hence no page faults, per call)."""
    key = (tag, shape, like.dtype, like.device)
    buf = _BUFFERS.get(key)
    if buf is None:
        if len(_BUFFERS) > 64:  # shapes change with the presets: keep the cache bounded
            _BUFFERS.clear()
        buf = _BUFFERS[key] = torch.empty(shape, dtype=like.dtype, device=like.device)
    return buf


def folded_forward(model: FoldedModel, x: Tensor, block: int = FORWARD_BLOCK) -> tuple[Tensor, Tensor]:
    """Raw inputs (E', B, in) -> raw (mean, logvar), each (E', B, out): the planner's hot path.

    Rows go through all layers in blocks of ``block`` (cache-resident activations, reused
    buffers); each block is bmm into a scratch buffer, in-place bias add and swish. (A measured
    departure from one big bmm per layer: same maths, rounding may differ in the last bit.)

    A CPU model with ``onednn`` packed weights (:func:`with_onednn`) runs :func:`_onednn_forward`
    instead when the batch is large enough (:func:`use_onednn`): the same maths, 1.4-1.9x faster
    at the realtime and PETS-reacher settings, rounding different in the last bits."""
    packed = model.onednn
    if packed is not None and x.device.type == "cpu" and use_onednn(model, x.shape[1]):
        return _onednn_forward(model, packed, x)
    E, B = x.shape[0], x.shape[1]
    last = len(model.weights) - 1
    n_out = model.weights[-1].shape[-1]
    out = torch.empty(E, B, n_out, dtype=x.dtype, device=x.device)
    step = B if x.device.type != "cpu" else block  # a GPU wants the whole batch in one launch
    for r0 in range(0, B, step):
        rows = min(step, B - r0)
        h = x[:, r0 : r0 + rows]
        for i in range(last + 1):
            w = model.weights[i]
            buf = out[:, r0 : r0 + rows] if i == last else _buffer(i % 2, (E, rows, w.shape[-1]), x)
            torch.bmm(h, w, out=buf)
            buf.add_(model.biases[i])
            if i < last:
                _swish(buf)
            h = buf
    o = model.max_logvar.shape[0]
    mean, lv = out[..., :o], out[..., o : 2 * o]  # columns past 2 o: the last layer's zero padding
    return mean, bound_logvar(lv, model.max_logvar, model.min_logvar) + model.logvar_shift


#: rows per oneDNN call of the CPU forward (per member): 800 measured fastest of 256-1600 at the
#: PETS-reacher batch (1600 rows per member), and the realtime batch (100) is one call
ONEDNN_BLOCK = 800
#: below this many rows per member the first layer (15 inputs: each oneDNN call is mostly its fixed
#: ~10 us overhead) is one bmm over all members, bias and swish in place (5 members, one core: 56 us
#: against oneDNN's 102 at 100 rows, even at 300 rows, oneDNN ahead from 400)
ONEDNN_FIRST_LAYER_MIN_ROWS = 300
#: oneDNN is used only when a member's largest layer has at least this many multiply-adds per step
#: (rows x in x out): each oneDNN call costs ~10-14 us on top of its product and there are E per layer
#: against one bmm, so small models stay faster on bmm (same-run, one loaded core: 200 x 200 layers at
#: 100 rows 0.63x the bmm time, 128 x 128 at 100 rows 0.82x per layer but no gain over the whole
#: planner, 64 x 64 1.7x slower). 2e6 keeps the arm preset (3 x 128, 100 rows: 1.6e6) on bmm, unchanged.
ONEDNN_MIN_WORK = 2_000_000
_onednn_ok: bool | None = None


def onednn_available() -> bool:
    """Whether this torch has oneDNN's packed linear (``torch.ops.mkldnn._linear_pointwise``)."""
    global _onednn_ok
    if _onednn_ok is None:
        try:
            w = torch.ops.mkldnn._reorder_linear_weight(torch.ones(2, 3), 4)
            y = torch.ops.mkldnn._linear_pointwise(torch.ones(4, 3), w, torch.zeros(2), "swish", [], "")
            _onednn_ok = bool(torch.allclose(y, F.silu(torch.full((4, 2), 3.0))))
        except (AttributeError, RuntimeError, NotImplementedError):
            _onednn_ok = False
    return _onednn_ok


class OneDNNLayers:
    """A folded model's layers for oneDNN's linear (its CPU kernels), one list per member.

    Why: on the AMD EPYC CPUs the benchmarks run on, MKL takes its generic (AVX2) code path, and
    ``torch.bmm`` at the planner's shapes reaches about 105 GFLOP/s of one core; oneDNN's kernels
    use AVX-512 there (a 2048^2 product: ~240 GFLOP/s against MKL's ~107) and fuse the bias add and
    the swish into the product, so no separate passes over the activations remain. Each member's
    weight is re-laid-out once here (``_reorder_linear_weight``), not per call. The last layer keeps
    its ``2 out`` columns (no zero padding: oneDNN gains nothing from it).

    Pickles and deep-copies by packing again from the dense tensors (packed tensors are opaque).
    """

    def __init__(self, weights: list[Tensor], biases: list[Tensor], n_out: int, rows: int = ONEDNN_BLOCK):
        self._dense = (weights, biases, n_out, rows)
        last = len(weights) - 1
        #: multiply-adds per row of the member's largest layer (see ONEDNN_MIN_WORK)
        self.max_layer_work = max(
            int(w.shape[1]) * (n_out if i == last else int(w.shape[2])) for i, w in enumerate(weights)
        )
        self.layers: list[list[tuple[Tensor, Tensor]]] = []
        for e in range(int(weights[0].shape[0])):
            member = []
            for i, (w, b) in enumerate(zip(weights, biases)):
                w_e, b_e = (w[e, :, :n_out], b[e, 0, :n_out]) if i == last else (w[e], b[e, 0])
                # oneDNN's linear takes (out, in) weights: y = x W^T + b
                packed = torch.ops.mkldnn._reorder_linear_weight(w_e.t().contiguous(), rows)
                member.append((packed, b_e.contiguous()))
            self.layers.append(member)

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return (OneDNNLayers, self._dense)


def with_onednn(model: FoldedModel, rows: int = ONEDNN_BLOCK) -> FoldedModel:
    """``model`` with its weights packed for the oneDNN forward (unchanged if oneDNN is missing or
    the weights are not float32 on the CPU)."""
    w0 = model.weights[0]
    if w0.device.type != "cpu" or w0.dtype != torch.float32 or not onednn_available():
        return model
    n_out = 2 * int(model.max_logvar.shape[0])
    return model._replace(onednn=OneDNNLayers(model.weights, model.biases, n_out, rows))


def use_onednn(model: FoldedModel, rows: int, threads: int | None = None) -> bool:
    """Whether :func:`folded_forward` takes oneDNN for ``rows`` rows per member on ``threads`` torch
    threads (default: torch's setting): packed weights and enough work per call, at least
    :data:`ONEDNN_MIN_WORK` x threads^2. (With 2 threads each call's rows are split and every call
    forks and joins: at 2 threads, load ~6, the PETS-reacher planner took 0.47-0.53x the bmm
    planner's time but the realtime one 0.95-1.3x, so the realtime batch stays on bmm there.)"""
    if model.onednn is None:
        return False
    th = torch.get_num_threads() if threads is None else threads
    return rows * model.onednn.max_layer_work >= ONEDNN_MIN_WORK * th * th


def _onednn_forward(model: FoldedModel, packed: OneDNNLayers, x: Tensor) -> tuple[Tensor, Tensor]:
    """:func:`folded_forward` by oneDNN: per member, blocks of ``ONEDNN_BLOCK`` rows through all layers,
    each layer one call with the bias and the swish fused in (swish as oneDNN computes it: the same
    function, rounded differently in the last bits)."""
    linear = torch.ops.mkldnn._linear_pointwise
    E, B = x.shape[0], x.shape[1]
    first = 0
    if B < ONEDNN_FIRST_LAYER_MIN_ROWS and len(model.weights) > 1:
        x = torch.bmm(x, model.weights[0], out=_buffer(0, (E, B, model.weights[0].shape[-1]), x))
        _swish(x.add_(model.biases[0]))
        first = 1
    parts = []
    for layers, xe in zip(packed.layers, x.unbind(0)):
        *hidden, (w_out, b_out) = layers[first:]
        for r0 in range(0, B, ONEDNN_BLOCK):
            h = xe if B <= ONEDNN_BLOCK else xe[r0 : r0 + ONEDNN_BLOCK]
            for w, b in hidden:
                h = linear(h, w, b, "swish", [], "")
            parts.append(linear(h, w_out, b_out, "none", [], ""))
    out = (parts[0] if len(parts) == 1 else torch.cat(parts)).view(E, B, -1)
    o = model.max_logvar.shape[0]
    mean, lv = out[..., :o], out[..., o:]
    return mean, bound_logvar(lv, model.max_logvar, model.min_logvar) + model.logvar_shift


def fit_ensemble(
    model: ProbabilisticEnsemble,
    inputs: Tensor,
    targets: Tensor,
    *,
    generator: torch.Generator,
    optimizer: torch.optim.Optimizer,
    max_epochs: int = 100,
    batch_size: int = 32,
    holdout_ratio: float = 0.1,
    max_holdout: int = 5000,
    patience: int = 5,
    bootstrap: bool = True,
    max_steps: int | None = None,
) -> dict[str, float]:
    """Train ``model`` on (N, in) inputs / (N, out) targets (raw units), PETS style (module docstring).

    Returns ``{"model_loss", "model_holdout_mse", "model_epochs", "model_steps"}``; the holdout MSE is
    the elites' mean, in normalised output units (1.0 = no better than predicting the mean).
    """
    n = inputs.shape[0]
    if n < 2:
        raise ValueError(f"need at least 2 transitions to train the model, got {n}")
    E = model.members
    dev = inputs.device  # the data, the model and the generator live on one device
    perm = torch.randperm(n, generator=generator, device=dev)
    n_hold = min(int(n * holdout_ratio), max_holdout) if n >= 10 else 0
    hold, train = perm[:n_hold], perm[n_hold:]
    model.fit_normaliser(inputs[train], targets[train])
    xn = (inputs - model.in_mean) / model.in_std
    yn = (targets - model.out_mean) / model.out_std
    nt = train.shape[0]
    # bootstrap: each member draws nt indices with replacement (PETS); else each sees the whole set
    boot = (
        train[torch.randint(nt, (E, nt), generator=generator, device=dev)]
        if bootstrap
        else train.expand(E, nt)
    )
    best = torch.full((E,), float("inf"), device=dev)
    best_state = [p.detach().clone() for p in _member_params(model)]
    epochs_since, steps, epochs_run, last_loss = 0, 0, 0, float("nan")
    for epoch in range(1, max_epochs + 1):
        epochs_run = epoch
        order = torch.argsort(torch.rand(E, nt, generator=generator, device=dev), dim=1)
        idx_all = torch.gather(boot, 1, order)
        losses = []
        for s in range(0, nt, batch_size):
            idx = idx_all[:, s : s + batch_size]  # (E, b)
            loss = model.loss(xn[idx], yn[idx])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
            steps += 1
            if max_steps is not None and steps >= max_steps:
                break
        last_loss = sum(losses) / max(len(losses), 1) / E
        mse = _member_mse(model, xn[hold] if n_hold else xn[train], yn[hold] if n_hold else yn[train])
        improved = mse < 0.99 * best  # > 1 % relative improvement (inf at the start)
        if bool(improved.any()):
            epochs_since = 0
            with torch.no_grad():
                for p, keep in zip(_member_params(model), best_state):
                    keep[improved] = p.detach()[improved]
            best = torch.where(improved, mse, best)
        else:
            epochs_since += 1
        if epochs_since >= patience or (max_steps is not None and steps >= max_steps):
            break
    with torch.no_grad():  # every member ends with its best weights (early stopping per member)
        for p, keep in zip(_member_params(model), best_state):
            p.copy_(keep)
        mse = _member_mse(model, xn[hold] if n_hold else xn[train], yn[hold] if n_hold else yn[train])
        model.elites.copy_(torch.argsort(mse)[: model.num_elites])
    return {
        "model_loss": last_loss,
        "model_holdout_mse": float(mse[model.elites].mean()),
        "model_epochs": float(epochs_run),
        "model_steps": float(steps),
    }


def _member_params(model: ProbabilisticEnsemble) -> list[Tensor]:
    """The parameters with a leading member axis (weights and biases)."""
    return [*model.weights, *model.biases]


@torch.no_grad()
def _member_mse(model: ProbabilisticEnsemble, xn: Tensor, yn: Tensor) -> Tensor:
    """Per-member MSE of the predicted mean (normalised units) on a common set: (E,)."""
    mean, _ = model.forward_normed(xn.expand(model.members, *xn.shape))
    return ((mean - yn) ** 2).mean(dim=(1, 2))
