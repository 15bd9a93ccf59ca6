"""The learning maths of Human-in-the-loop Transfer Learning §2: the 4-30-4 network, pre-training, the 4 -> 12 transfer, U(a),
the teaching signals and one online update.

* Network (§2.1, §2.3): inputs -> 30 sigmoid -> 4 outputs. The paper says the output layer repeats
  the hidden layer's weighted sum + bias + sigmoid, so outputs are ``sigmoid(k z)`` (k = 1; k = 0.5
  is Eq. 6 of Experiment G). The executed action is the most activated output.
* Pre-training (Algorithm 1 lines 4-8): MSE against the annotated one-hot teacher, SGD.
* Transfer (§2.2, Algorithm 1 lines 9-11): the pre-trained first-layer weights overwrite the first
  4 columns of the 12-input layer, the other 8 columns keep a fresh random init; the first-layer
  bias and the output layer are copied. Missing history is fed as zeros (§2.3).
* Online learning (§2.3, Algorithm 3): U(a(t)) (Eqs 1-2) from the two nearest sensors at t,
  teaching signal T (Eqs 3-4): winner 1 / others 0 if U >= 0, winner 0 / others 1 if U < 0;
  MSE(output, T), one SGD step with momentum ("an exponential decay factor which gradually reduces
  the influence of past gradients") and a small weight decay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


class HitlNet(nn.Module):
    """``n_in`` -> ``hidden`` sigmoid -> ``n_out`` sigmoid(k z) (Human-in-the-loop Transfer Learning Fig. 1)."""

    def __init__(
        self,
        n_in: int,
        hidden: int = 30,
        n_out: int = 4,
        k: float = 1.0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.n_in, self.hidden, self.n_out, self.k = n_in, hidden, n_out, float(k)
        self.fc1 = nn.Linear(n_in, hidden)
        self.fc2 = nn.Linear(hidden, n_out)
        if generator is not None:  # torch's default init, drawn from our generator (reproducible)
            for layer in (self.fc1, self.fc2):
                bound = 1.0 / float(np.sqrt(layer.in_features))
                with torch.no_grad():
                    layer.weight.uniform_(-bound, bound, generator=generator)
                    layer.bias.uniform_(-bound, bound, generator=generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.k * self.fc2(torch.sigmoid(self.fc1(x))))


def expand_inputs(pre: HitlNet, n_in: int, generator: torch.Generator | None = None) -> HitlNet:
    """The RL network with ``n_in`` inputs initialised from the pre-trained ``pre`` (§2.2)."""
    if n_in < pre.n_in:
        raise ValueError(f"cannot expand a {pre.n_in}-input network to {n_in} inputs")
    net = HitlNet(n_in, pre.hidden, pre.n_out, pre.k, generator)
    with torch.no_grad():
        net.fc1.weight[:, : pre.n_in] = pre.fc1.weight  # first 4 columns: pre-trained; the rest random
        net.fc1.bias.copy_(pre.fc1.bias)
        net.fc2.weight.copy_(pre.fc2.weight)
        net.fc2.bias.copy_(pre.fc2.bias)
    return net


def distance_gain(prev: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
    """U(a(t)) (Eqs 1-2) for readings (B, 4): sqrt(sum d_i(t+1)^2) - sqrt(sum d_i(t)^2) over the
    two sensors with the smallest readings at t (ties: the first sensor in front, rear, right, left)."""
    idx = torch.sort(prev, dim=-1, stable=True).indices[..., :2]
    before = torch.gather(prev, -1, idx)
    after = torch.gather(new, -1, idx)
    return after.pow(2).sum(-1).sqrt() - before.pow(2).sum(-1).sqrt()


def teaching_signal(winner: torch.Tensor, u: torch.Tensor, n_out: int = 4) -> torch.Tensor:
    """T (B, n_out) of Eqs 3-4: one-hot(winner) if U >= 0, else its complement."""
    one_hot = torch.nn.functional.one_hot(winner.long(), n_out).to(u.dtype)
    good = (u >= 0).to(u.dtype)[:, None]
    return good * one_hot + (1.0 - good) * (1.0 - one_hot)


def mse_step(net: HitlNet, opt: torch.optim.Optimizer, x: torch.Tensor, target: torch.Tensor) -> float:
    """One SGD step on MSE(net(x), target); returns the loss before the step."""
    loss = torch.mean((net(x) - target) ** 2)
    opt.zero_grad()
    loss.backward()
    opt.step()
    return float(loss.detach())


@dataclass(frozen=True)
class PretrainResult:
    net: HitlNet
    losses: list[float]  # mean MSE per epoch
    accuracy: float  # share of annotated readings whose argmax matches the label after training


def pretrain(
    readings: np.ndarray,
    labels: np.ndarray,
    *,
    scale_cm: float,
    hidden: int = 30,
    k: float = 1.0,
    epochs: int = 300,
    lr: float = 0.5,
    batch_size: int = 10,
    seed: int = 0,
) -> PretrainResult:
    """Supervised pre-training of the 4-input network on annotated readings (Algorithm 1 lines 4-8).

    readings: (N, 4) cm; labels: (N,) action index 0..3 (rows labelled -1 are skipped).
    """
    readings, labels = np.asarray(readings, float), np.asarray(labels, int)
    keep = labels >= 0
    if keep.sum() == 0:
        raise ValueError("pretrain: no labelled readings")
    x = torch.as_tensor(readings[keep] / scale_cm, dtype=torch.float32)
    y = torch.nn.functional.one_hot(torch.as_tensor(labels[keep]), 4).float()
    g = torch.Generator().manual_seed(seed)
    net = HitlNet(4, hidden, 4, k, g)
    opt = torch.optim.SGD(net.parameters(), lr=lr)
    losses = []
    from tqdm import tqdm

    # a minute or more on a busy CPU: a bar in a terminal (disable=None: none when stderr is not one)
    for _ in tqdm(
        range(epochs), desc="pre-training on annotated readings", unit="epoch", disable=None, leave=False
    ):
        perm = torch.randperm(len(x), generator=g)
        tot = 0.0
        for i in range(0, len(x), batch_size):
            b = perm[i : i + batch_size]
            tot += mse_step(net, opt, x[b], y[b]) * len(b)
        losses.append(tot / len(x))
    with torch.no_grad():
        acc = float((net(x).argmax(-1) == y.argmax(-1)).float().mean())
    return PretrainResult(net, losses, acc)
