"""Bootstrapped Q heads for an uncertainty-triggered "I don't know" (a departure from the grasper paper's mechanism).

The grasper paper's "I don't know" is an eighth output that wins when its learned value is the
highest. teachbot's ``idk_rule="heads"`` replaces that test with one on **epistemic uncertainty**,
measured the way Bootstrapped DQN does (Osband, Blundell, Pritzel & Van Roy, *Deep Exploration via
Bootstrapped DQN*, NeurIPS 2016): K small output heads share the paper's trunk (N^2 -> 40 -> 40);
each head keeps its own Glorot draw and learns from its own bootstrap sample of the replay (a
Bernoulli(p) mask drawn once per stored transition, Osband et al. §3; ``head_p``, default 1: every
head learns from every transition and the heads differ by their initial draws and their own
targets, the setting that did best on development seeds, docs/guides/idk.md). Where the data pin a state's
values down, the heads agree; where they have not (a state never visited, an action never tried
there, a black image that could be anything), each head extrapolates from its own random draw and
they disagree. That disagreement is what "the network does not know" means here.

**The measure** (for one image, Q_k(s, a) the value of head k for the 7 real actions):

* the ensemble's action a* = argmax_a mean_k Q_k(s, a);
* ``agree`` = the share of heads whose own greedy action is a*;
* ``spread`` = the standard deviation over heads of Q_k(s, a*) (population, ddof 0).

"I don't know" fires when ``agree < idk_agree`` or, with ``idk_spread`` > 0, when
``spread > idk_spread``; a uniformly random one of the 7 real actions is then executed, as in the
paper. The heads' eighth (IDK) output is never chosen nor trained: an IDK step trains the action it
executed (the revelation factor has no role), and targets take the max over the 7 real actions.

**The update** (Osband et al. §3): head k regresses on the transitions its mask holds, with its own
target y_k = r + gamma max_a' Q_k(s', a') (eq. 1 of the grasper paper, per head; no target network,
as in the paper); each head's gradient is that of the paper's Keras loss on its own, and the shared
trunk receives the mean of the heads' gradients (1/K, as Osband et al. normalise it), so the trunk
learns at the paper's rate whatever K.

**Layout.** The K heads are one stacked output layer: ``W[2]`` is (40, K * 8) and ``b[2]`` (K * 8,),
head k in columns k*8 .. k*8+7. The forward pass is therefore :class:`NumpyQ`'s unchanged, a
checkpoint's ``l3`` is an ``nn.Linear(40, K * 8)`` (it loads into :class:`QNet`), and the numpy-only
export is the same file with a wider last layer (``teachbot.embedded.qpolicy``).
"""

from __future__ import annotations

import numpy as np
import torch

from teachbot.agents.idk_dqn.network import N_ACTIONS, LossKind, NumpyQ, QNet


def head_uncertainty(q: np.ndarray, n_real: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a*, agree, spread) for stacked head values ``q`` (..., K, n_out); the measure above.

    Shapes: a* (...,) int, agree (...,) in [1/K, 1], spread (...,) >= 0.
    """
    qr = q[..., :n_real]
    a_star = qr.mean(-2).argmax(-1)
    agree = (qr.argmax(-1) == a_star[..., None]).mean(-1)
    at = np.take_along_axis(qr, a_star[..., None, None], axis=-1)[..., 0]  # (..., K)
    return a_star, agree, at.std(-1)


def idk_fires(agree: np.ndarray, spread: np.ndarray, idk_agree: float, idk_spread: float) -> np.ndarray:
    """Where "I don't know" fires: the heads disagree on the action, or (idk_spread > 0) spread too far."""
    out = np.asarray(agree) < idk_agree
    if idk_spread > 0:
        out = out | (np.asarray(spread) > idk_spread)
    return out


class HeadsQ(NumpyQ):
    """The paper's trunk with ``n_heads`` stacked output heads; forward returns (B, K * n_actions)."""

    def __init__(
        self,
        n_inputs: int,
        hidden: int = 40,
        n_actions: int = N_ACTIONS,
        n_heads: int = 5,
        rng: np.random.Generator | None = None,
    ):
        rng = rng or np.random.default_rng(0)
        super().__init__(n_inputs, hidden, n_actions, rng=rng)  # trunk + head 0: NumpyQ's Glorot draw
        lim = np.sqrt(6.0 / (hidden + n_actions))  # each head is a Glorot-uniform (hidden, 8) layer
        extra = [rng.uniform(-lim, lim, (hidden, n_actions)).astype(np.float32) for _ in range(n_heads - 1)]
        self.W[2] = np.ascontiguousarray(np.concatenate([self.W[2], *extra], axis=1))
        self.b[2] = np.zeros(n_heads * n_actions, np.float32)
        self.n_heads, self.n_actions = int(n_heads), int(n_actions)

    def heads(self, x: np.ndarray) -> np.ndarray:
        """Q (B, K, n_actions) for x (B, N^2)."""
        return self.forward(x).reshape(len(x), self.n_heads, self.n_actions)

    def sgd_step(  # type: ignore[override]
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        gamma: float,
        n_greedy: int,
        lr: float,
        kind: LossKind = "keras",
        td_clip: float = 0.0,
        y_range: tuple[float, float] | None = None,
        mask: np.ndarray | None = None,
    ) -> float:
        """One masked SGD step of every head (exactly :func:`heads_sgd_step`); returns the mean head loss.

        ``mask`` (B, K): which heads train on which sample (None: all of them).
        """
        B, K, A = len(action), self.n_heads, self.n_actions
        m = np.ones((B, K), np.float32) if mask is None else np.asarray(mask, np.float32)
        y = reward[:, None] + gamma * (1.0 - terminated)[:, None] * self.heads(next_obs)[:, :, :n_greedy].max(
            2
        )
        if y_range is not None:
            y = np.clip(y, y_range[0], y_range[1])
        h1 = np.maximum(obs @ self.W[0] + self.b[0], 0.0)
        h2 = np.maximum(h1 @ self.W[1] + self.b[1], 0.0)
        q = (h2 @ self.W[2] + self.b[2]).reshape(B, K, A)
        rows = np.arange(B)
        err = (q[rows, :, action] - y) * m  # (B, K); 0 where the head's mask leaves the sample out
        denom = B * A if kind == "keras" else B
        if td_clip > 0:
            a = np.abs(err)
            sq = np.where(a <= td_clip, err**2, 2.0 * td_clip * (a - 0.5 * td_clip))
            err = np.clip(err, -td_clip, td_clip)
        else:
            sq = err**2
        loss = float(sq.sum() / denom / K)
        dq3 = np.zeros_like(q)
        dq3[rows, :, action] = 2.0 * err / denom  # each head: the paper's loss gradient on its own
        dq = dq3.reshape(B, K * A)
        dh2 = (dq @ self.W[2].T) * (h2 > 0) / K  # the trunk: the mean of the heads' gradients
        dh1 = (dh2 @ self.W[1].T) * (h1 > 0)
        grads = [(obs.T @ dh1, dh1.sum(0)), (h1.T @ dh2, dh2.sum(0)), (h2.T @ dq, dq.sum(0))]
        for k, (gw, gb) in enumerate(grads):
            self.W[k] -= lr * gw.astype(np.float32)
            self.b[k] -= lr * gb.astype(np.float32)
        return loss


def heads_sgd_step(
    qnet: QNet,
    opt: torch.optim.Optimizer,
    n_heads: int,
    obs: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    mask: torch.Tensor,
    gamma: float,
    n_greedy: int,
    kind: LossKind = "keras",
    td_clip: float = 0.0,
    y_range: tuple[float, float] | None = None,
) -> float:
    """The PyTorch reference of :meth:`HeadsQ.sgd_step` (autograd; the trunk's gradient scaled 1/K by a hook)."""
    B = len(action)
    with torch.no_grad():
        best = qnet(next_obs).view(B, n_heads, -1)[:, :, :n_greedy].max(2).values
        y = reward[:, None] + gamma * (1.0 - terminated)[:, None] * best
        if y_range is not None:
            y = y.clamp(y_range[0], y_range[1])
    h2 = torch.relu(qnet.l2(torch.relu(qnet.l1(obs))))
    h2.register_hook(lambda g: g / n_heads)
    q = qnet.l3(h2).view(B, n_heads, -1)
    q_a = q[torch.arange(B), :, action.long()]  # (B, K)
    if td_clip > 0:
        sq = 2.0 * torch.nn.functional.huber_loss(q_a, y, reduction="none", delta=td_clip)
    else:
        sq = (q_a - y) ** 2
    denom = B * q.shape[2] if kind == "keras" else B
    loss = (sq * mask).sum() / denom  # the sum over heads: each head's gradient unscaled
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach()) / n_heads
