"""One small network per action, stored as stacked tensors so all actions run as one tensor op.

The Lifelong Learning Perspective paper uses a separate net per action both for Q (46 -> 8 -> 1, §II/§IV) and for the action
models M_a (46 -> 15 -> 46 + reward, §III/§IV). :class:`PerActionMLP` holds the A nets as weight
tensors W1 (A, in, h), b1 (A, h), W2 (A, h, out), b2 (A, out) and evaluates

* ``all(x)``: every action's net on a batch, (B, in) -> (B, A, out) (one einsum);
* ``taken(x, a)``: each row's own action's net, (B, in), (B,) -> (B, out) (gathered weights).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class PerActionMLP(nn.Module):
    """A tanh MLP with one hidden layer per action, batched over actions."""

    def __init__(
        self,
        n_actions: int,
        n_in: int,
        n_hidden: int,
        n_out: int,
        generator: torch.Generator,
        zero_output: bool = False,
    ):
        super().__init__()
        self.n_actions, self.n_in, self.n_hidden, self.n_out = n_actions, n_in, n_hidden, n_out
        k1, k2 = 1.0 / math.sqrt(n_in), 1.0 / math.sqrt(n_hidden)
        self.w1 = nn.Parameter((torch.rand(n_actions, n_in, n_hidden, generator=generator) * 2 - 1) * k1)
        self.b1 = nn.Parameter((torch.rand(n_actions, n_hidden, generator=generator) * 2 - 1) * k1)
        w2 = (torch.rand(n_actions, n_hidden, n_out, generator=generator) * 2 - 1) * k2
        # zero_output: "initially, all values Q(s, a) are set to zero" (§II)
        self.w2 = nn.Parameter(torch.zeros_like(w2) if zero_output else w2)
        self.b2 = nn.Parameter(torch.zeros(n_actions, n_out))

    def all(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in) -> (B, A, out): every action's net."""
        h = torch.tanh(torch.einsum("bi,aih->bah", x, self.w1) + self.b1)
        return torch.einsum("bah,aho->bao", h, self.w2) + self.b2

    def taken_with_input_grad(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(out (B,), ∂out/∂x (B, in)) of each row's own action's net, for n_out = 1.

        The input gradient of a one-hidden-layer tanh net in closed form, W1 ((1 - h²) ⊙ w2): this is
        what Tangent-Prop differentiates, here with one ordinary backward pass through the formula
        (no double backprop). Computed for every action, then the row's action is picked (no
        weight gathers, whose backward is a slow scatter).
        """
        h = torch.tanh(torch.einsum("bi,aih->bah", x, self.w1) + self.b1)
        out = torch.einsum("bah,ah->ba", h, self.w2[..., 0]) + self.b2[:, 0]
        grad = torch.einsum("bah,aih->bai", (1 - h * h) * self.w2[..., 0], self.w1)
        rows = torch.arange(len(x))
        return out[rows, a], grad[rows, a]

    def taken(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """(B, in), (B,) long -> (B, out): row b through the net of action a[b]."""
        h = torch.tanh(torch.einsum("bi,bih->bh", x, self.w1[a]) + self.b1[a])
        return torch.einsum("bh,bho->bo", h, self.w2[a]) + self.b2[a]

    def one(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """(in,), () long -> (out,): one input, one action (for torch.func.jacrev under vmap)."""
        i = a.reshape(1)  # index_select (not w1[a]) so that vmap can batch over a
        h = torch.tanh(x @ self.w1.index_select(0, i)[0] + self.b1.index_select(0, i)[0])
        return h @ self.w2.index_select(0, i)[0] + self.b2.index_select(0, i)[0]
