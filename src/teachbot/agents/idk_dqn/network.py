"""Robotic Grasper using Raspberry Pi §V-A's Q-network and its one-step Q-learning update (eqs. 1-3 on a batch).

N^2 grayscale inputs -> 40 ReLU -> 40 ReLU -> 8 linear outputs (motor 1 CW/CCW, motor 2 CW/CCW,
motor 3 CW/CCW, gripper, "I don't know"). "The weights are randomly initialized": we use Keras'
defaults (the paper's framework): Glorot-uniform weights, zero biases.

Two implementations of the same maths:

* :class:`NumpyQ` - what the agent trains: forward and a hand-written backward pass in numpy.
  Departure from the house style (torch): a 100-40-40-8 network is so small that torch's per-op
  and autograd overhead dominates (about 20x slower per SGD step on these CPUs), and the paper's
  point is that this runs on a Raspberry Pi, where numpy is what one has.
* :class:`QNet` + :func:`sgd_step` - the PyTorch reference (autograd, ``torch.optim.SGD``); the
  tests check that one numpy step equals one torch step, and the agent's ``state_dict`` is this
  module's (``l1.weight`` is (out, in), as ``nn.Linear``), so a checkpoint loads into ``QNet``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from torch import nn

LossKind = Literal["keras", "action"]

N_ACTIONS = 8
IDK = 7


class QNet(nn.Module):
    """x (B, N^2) in [0, 1] -> Q (B, 8)."""

    def __init__(
        self,
        n_inputs: int,
        hidden: int = 40,
        n_actions: int = N_ACTIONS,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.l1 = nn.Linear(n_inputs, hidden)
        self.l2 = nn.Linear(hidden, hidden)
        self.l3 = nn.Linear(hidden, n_actions)
        for layer in (self.l1, self.l2, self.l3):
            nn.init.xavier_uniform_(layer.weight, generator=generator)
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.l3(torch.relu(self.l2(torch.relu(self.l1(x)))))


def q_targets(
    qnet: QNet,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    n_greedy: int,
    y_range: tuple[float, float] | None = None,
) -> torch.Tensor:
    """y = R + gamma * max_a' Q(s', a') (Robotic Grasper using Raspberry Pi eq. 1), no bootstrap from a terminal s'.

    ``y_range`` (lo, hi): clip y into the range every true return lies in (a stabilisation the paper
    does not have; see :class:`~teachbot.agents.idk_dqn.agent.IdkDQNConfig` ``target_clip``).

    ``n_greedy`` is how many outputs the policy can pick: 8 with IDK (choosing "I don't know" at s'
    is one of the agent's options, so its value counts in the max), 7 for the epsilon-greedy
    baseline, whose IDK output is never used.
    """
    with torch.no_grad():
        best = qnet(next_obs)[:, :n_greedy].max(dim=1).values
    y = reward + gamma * (1.0 - terminated) * best
    return y if y_range is None else y.clamp(y_range[0], y_range[1])


def td_loss(
    qnet: QNet,
    obs: torch.Tensor,
    action: torch.Tensor,
    target: torch.Tensor,
    kind: LossKind = "keras",
    td_clip: float = 0.0,
) -> torch.Tensor:
    """The regression loss towards eq. (1)'s targets.

    ``keras`` (default): the paper's Keras recipe (the usual Keras DQN of 2018): the target vector is
    the network's own prediction with the taken action's entry replaced by y, and the loss is Keras'
    ``mse`` over all 8 outputs and the batch, so only the taken action gets a gradient, scaled by 1/8.
    ``action``: mean over the batch of (Q(s, a) - y)^2 (a PyTorch DQN's usual loss; 8x the step).

    ``td_clip`` c > 0: Mnih et al.'s error clipping (the grasper paper's reference [2]): each squared error
    becomes 2 * Huber_c(err), equal to err^2 for |err| <= c and linear beyond, so the gradient's TD
    error is clipped to [-c, c]. A stabilisation the paper does not mention (see docs/guides/idk.md).
    """
    q = qnet(obs)
    q_a = q.gather(1, action.long().view(-1, 1)).squeeze(1)
    err = q_a - target
    sq = (
        err**2
        if td_clip <= 0
        else 2.0 * nn.functional.huber_loss(q_a, target, reduction="none", delta=td_clip)
    )
    if kind == "keras":
        return sq.sum() / q.numel()
    return sq.mean()


def sgd_step(
    qnet: QNet,
    opt: torch.optim.Optimizer,
    obs: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    n_greedy: int,
    kind: LossKind = "keras",
    td_clip: float = 0.0,
    y_range: tuple[float, float] | None = None,
) -> float:
    """One SGD step of eq. (3) on a batch (the learning rate lives in ``opt``); returns the loss."""
    y = q_targets(qnet, reward, next_obs, terminated, gamma, n_greedy, y_range)
    loss = td_loss(qnet, obs, action, y, kind, td_clip)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


class NumpyQ:
    """The same network in numpy: ``W[k]`` is (in, out) so that ``h = x @ W + b``."""

    def __init__(
        self,
        n_inputs: int,
        hidden: int = 40,
        n_actions: int = N_ACTIONS,
        rng: np.random.Generator | None = None,
    ):
        rng = rng or np.random.default_rng(0)
        sizes = [n_inputs, hidden, hidden, n_actions]
        self.W: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            lim = np.sqrt(6.0 / (fan_in + fan_out))  # Glorot uniform (Keras' default)
            self.W.append(rng.uniform(-lim, lim, (fan_in, fan_out)).astype(np.float32))
            self.b.append(np.zeros(fan_out, np.float32))

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Q (B, 8) for x (B, N^2)."""
        h = x
        for k in range(2):
            h = np.maximum(h @ self.W[k] + self.b[k], 0.0)
        return h @ self.W[2] + self.b[2]

    def sgd_step(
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
    ) -> float:
        """One SGD step of eq. (3): exactly :func:`sgd_step` (same targets, loss and gradient)."""
        y = reward + gamma * (1.0 - terminated) * self.forward(next_obs)[:, :n_greedy].max(axis=1)
        if y_range is not None:
            y = np.clip(y, y_range[0], y_range[1])
        h1 = np.maximum(obs @ self.W[0] + self.b[0], 0.0)
        h2 = np.maximum(h1 @ self.W[1] + self.b[1], 0.0)
        q = h2 @ self.W[2] + self.b[2]
        rows = np.arange(len(action))
        err = q[rows, action] - y
        denom = q.size if kind == "keras" else len(action)
        if td_clip > 0:  # 2 * Huber_c: quadratic inside [-c, c], linear outside; gradient 2 clip(err)
            a = np.abs(err)
            sq = np.where(a <= td_clip, err**2, 2.0 * td_clip * (a - 0.5 * td_clip))
            err = np.clip(err, -td_clip, td_clip)
        else:
            sq = err**2
        loss = float(sq.sum() / denom)
        dq = np.zeros_like(q)
        dq[rows, action] = 2.0 * err / denom
        dh2 = (dq @ self.W[2].T) * (h2 > 0)
        dh1 = (dh2 @ self.W[1].T) * (h1 > 0)
        grads = [(obs.T @ dh1, dh1.sum(0)), (h1.T @ dh2, dh2.sum(0)), (h2.T @ dq, dq.sum(0))]
        for k, (gw, gb) in enumerate(grads):
            self.W[k] -= lr * gw.astype(np.float32)
            self.b[k] -= lr * gb.astype(np.float32)
        return loss

    # -- torch interchange (nn.Linear layout) ----------------------------------------------
    def torch_state(self) -> dict[str, torch.Tensor]:
        out = {}
        for k in range(3):
            out[f"l{k + 1}.weight"] = torch.from_numpy(self.W[k].T.copy())
            out[f"l{k + 1}.bias"] = torch.from_numpy(self.b[k].copy())
        return out

    def load_torch_state(self, state: dict[str, torch.Tensor]) -> None:
        for k in range(3):
            w = state[f"l{k + 1}.weight"].detach().cpu().numpy().T
            if w.shape != self.W[k].shape:
                raise ValueError(f"layer {k + 1}: checkpoint weight {w.shape} != network {self.W[k].shape}")
            self.W[k] = np.ascontiguousarray(w, np.float32)
            self.b[k] = state[f"l{k + 1}.bias"].detach().cpu().numpy().astype(np.float32).copy()

    def to_torch(self) -> QNet:
        net = QNet(self.W[0].shape[0], self.W[0].shape[1], self.W[2].shape[1])
        net.load_state_dict(self.torch_state())
        return net


class TorchQ:
    """:class:`NumpyQ`'s interface on a torch device: a :class:`QNet` stepped by :func:`sgd_step`.

    What the agent trains when its ``device`` resolves to CUDA (``device="cuda"``, or ``"auto"`` on
    a GPU machine). Built from a :class:`NumpyQ` (the same Glorot draw, so a seed gives the same
    initial network on every device); batches arrive as numpy arrays and go to the device once per
    step; plain SGD (no momentum) has no state, so the weights are the whole checkpoint.
    ``W`` / ``b`` are CPU numpy *copies* in NumpyQ's (in, out) layout (for export and inspection).
    """

    def __init__(self, source: NumpyQ, device: torch.device):
        self.device = device
        n_in, hidden, n_act = source.W[0].shape[0], source.W[0].shape[1], source.W[2].shape[1]
        self.net = QNet(n_in, hidden, n_act)
        self.net.load_state_dict(source.torch_state())
        self.net.to(device)
        self.opt = torch.optim.SGD(self.net.parameters(), lr=1.0)  # lr is set per step

    @property
    def W(self) -> list[np.ndarray]:
        return [layer.weight.detach().cpu().numpy().T.copy() for layer in self._layers()]

    @property
    def b(self) -> list[np.ndarray]:
        return [layer.bias.detach().cpu().numpy().copy() for layer in self._layers()]

    def _layers(self) -> tuple[nn.Linear, nn.Linear, nn.Linear]:
        return (self.net.l1, self.net.l2, self.net.l3)

    def _t(self, a: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), dtype=dtype).to(self.device)

    def forward(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.net(self._t(x)).cpu().numpy()

    def sgd_step(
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
    ) -> float:
        """:meth:`NumpyQ.sgd_step`'s step, by autograd on the device (float rounding may differ)."""
        for g in self.opt.param_groups:
            g["lr"] = lr
        return sgd_step(
            self.net,
            self.opt,
            self._t(obs),
            self._t(action, torch.long),
            self._t(reward),
            self._t(next_obs),
            self._t(terminated),
            gamma,
            n_greedy,
            kind,
            td_clip,
            y_range,
        )

    def torch_state(self) -> dict[str, torch.Tensor]:
        """CPU copies (nn.Linear layout): a checkpoint written on a GPU loads on a CPU-only machine."""
        return {k: v.detach().cpu().clone() for k, v in self.net.state_dict().items()}

    def load_torch_state(self, state: dict[str, torch.Tensor]) -> None:
        for k, layer in zip(("l1", "l2", "l3"), self._layers()):
            w = state[f"{k}.weight"]
            if tuple(w.shape) != tuple(layer.weight.shape):
                raise ValueError(
                    f"layer {k[1]}: checkpoint weight {tuple(w.shape[::-1])} != network "
                    f"{tuple(layer.weight.shape[::-1])}"
                )
        self.net.load_state_dict(state)  # copies onto the net's device
