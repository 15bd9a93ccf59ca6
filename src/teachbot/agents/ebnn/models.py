"""Action models M_a and the lifelong knowledge store (Lifelong Learning Perspective, §III and §IV).

M_a maps a 46-d percept to the next percept plus the immediate reward (46 -> 15 -> 46 + 1, one
net per action). They are trained *beforehand* on exploration data with Backpropagation and a
cross-validation scheme against over-fitting (a held-out split, early stopping per action net),
then frozen while Q is learned. The reward output is scaled by 1/100.

Two forms of the percept output (``form``, see :data:`MODEL_FORMS`):

* ``"direct"`` (the paper's: "each action model mapped 46 sensor values to 46 sensor
  predictions"): the net's output *is* s'. ∂M/∂s = W2ᵀ diag(1 - h²) W1ᵀ passes through 15 hidden
  units, so it has rank ≤ 15, and its diagonal is whatever the fit found.
* ``"residual"``: the net predicts the change s' - s, s' = s + Δ(s), so ∂M/∂s = I + ∂Δ/∂s: an
  identity is built into every slope, full rank whatever the data say.

The default is ``"direct"`` because it is the form whose slopes look like the paper's Fig. 5
("the bulk of positive gradients along the main diagonal, and the cross-dependencies between
different sensors") as a *learned* property. Measured on held-out exploration data (5 model
seeds, 3,000 training examples each, room A; docs/guides/ebnn.md): direct models' sonar-block
diagonal is positive in 85-90 % of its entries (91-98 % for the straight-ahead action), mean
+0.07, 1.4 x the mean |off-diagonal| entry, so a positive diagonal stands out *and* the
cross-dependencies are of the same order, as in the figure; effective rank ≈ 9 (≤ 15). Residual
models' diagonal is the built-in identity (mean +0.91, 15-19 x the off-diagonal): it would look
like a plain diagonal line beside which the cross-dependencies are barely visible, and it is there
whatever the data say. Both forms predict equally well (held-out RMS error 0.084-0.091 per value
for both, against 0.20 for "nothing changes"). ``"residual"`` stays available
(``model_form = "residual"``); store entries written before the option are residual.

:class:`ModelStore` is the robot's lifelong knowledge: the models' weights (weights-only
``torch.save``) together with what they were trained on, so a later task (another room, another
marker) loads them instead of learning from scratch.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from teachbot.agents.ebnn.nets import PerActionMLP
from teachbot.io import CheckpointError, atomic_save_torch, load_torch

STORE_FORMAT = 1
MODEL_FORMS = ("direct", "residual")


@dataclass
class ActionModels:
    """Frozen action models plus their validation error, provenance (``meta``) and output form.

    ``form`` says how the net's percept output is read: ``"direct"`` (it is s') or
    ``"residual"`` (it is s' - s). Models built without a recorded form (store entries and
    checkpoints written before the option existed) are residual.
    """

    net: PerActionMLP
    val_rmse: float
    meta: dict[str, Any] = field(default_factory=dict)
    form: str = "residual"

    def __post_init__(self) -> None:
        if self.form not in MODEL_FORMS:
            raise ValueError(f"action-model form {self.form!r}: not one of {MODEL_FORMS}")

    def predict(self, s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(next percept (B, D), reward (B,) in env units) for s (B, D), a (B,)."""
        with torch.no_grad():
            out = self.net.taken(s, a)
        nxt = s + out[:, :-1] if self.form == "residual" else out[:, :-1]
        return nxt, out[:, -1] * 100.0

    def rms_error(self, s: torch.Tensor, a: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """δ: the RMS error of the predicted next percept, per transition (B,) (for LOB*)."""
        pred, _ = self.predict(s, a)
        return ((pred - s_next) ** 2).mean(-1).sqrt()


def train_action_models(
    obs: np.ndarray,
    act: np.ndarray,
    reward: np.ndarray,
    next_obs: np.ndarray,
    n_actions: int,
    hidden: int = 15,
    seed: int = 0,
    val_frac: float = 0.25,
    lr: float = 1e-2,
    max_epochs: int = 1500,
    patience: int = 150,
    reward_weight: float = 1.0,
    form: str = "direct",
) -> ActionModels:
    """Fit one model per action (batched as one net stack) with early stopping on a held-out split.

    ``form``: ``"direct"`` fits s', ``"residual"`` fits s' - s (module docstring).

    Full-batch Adam; every ``max_epochs`` step evaluates the validation MSE of each action's net
    and keeps, per action, the weights of its best validation epoch; training stops once no net
    improved for ``patience`` epochs.
    """
    if form not in MODEL_FORMS:
        raise ValueError(f"action-model form {form!r}: not one of {MODEL_FORMS}")
    g = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    D = obs.shape[1]
    # group the examples by action into padded (A, n_max, .) tensors: every epoch is one bmm
    val_np = rng.random(len(obs)) < val_frac
    counts = np.bincount(act, minlength=n_actions)
    n_max = int(counts.max())
    X = torch.zeros(n_actions, n_max, D)
    Y = torch.zeros(n_actions, n_max, D + 1)
    is_val = torch.zeros(n_actions, n_max, dtype=torch.bool)
    valid = torch.zeros(n_actions, n_max, dtype=torch.bool)
    for k in range(n_actions):  # once, at setup
        i = np.flatnonzero(act == k)
        X[k, : len(i)] = torch.as_tensor(obs[i], dtype=torch.float32)
        target = next_obs[i] - obs[i] if form == "residual" else next_obs[i]
        Y[k, : len(i), :D] = torch.as_tensor(target, dtype=torch.float32)
        Y[k, : len(i), D] = torch.as_tensor(reward[i], dtype=torch.float32) / 100.0
        is_val[k, : len(i)] = torch.as_tensor(val_np[i])
        valid[k, : len(i)] = True
    tr_m, va_m = (valid & ~is_val).float(), (valid & is_val).float()
    n_tr, n_va = tr_m.sum(1).clamp(min=1), va_m.sum(1).clamp(min=1)
    w = torch.ones(D + 1)
    w[D] = reward_weight * D / 4  # the single reward output weighs like a quarter of the percept
    net = PerActionMLP(n_actions, D, hidden, D + 1, g)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    best = [p.detach().clone() for p in net.parameters()]
    best_val = torch.full((n_actions,), math.inf)

    def per_example_error() -> torch.Tensor:
        h = torch.tanh(torch.bmm(X, net.w1) + net.b1[:, None])
        return (((torch.bmm(h, net.w2) + net.b2[:, None]) - Y) ** 2 * w).mean(-1)  # (A, n_max)

    since = 0
    for _ in range(max_epochs):
        err = per_example_error()
        opt.zero_grad()
        ((err * tr_m).sum(1) / n_tr).sum().backward()
        opt.step()
        with torch.no_grad():
            per_a_va = (err.detach() * va_m).sum(1) / n_va  # early stopping on the held-out split
            better = per_a_va < best_val - 1e-7
            if better.any():
                since = 0
                best_val = torch.where(better, per_a_va, best_val)
                for b, p in zip(best, net.parameters()):
                    b[better] = p.detach()[better]
            else:
                since += 1
        if since >= patience:
            break
    with torch.no_grad():
        for b, p in zip(best, net.parameters()):
            p.copy_(b)
        h = torch.tanh(torch.bmm(X, net.w1) + net.b1[:, None])
        pred = (torch.bmm(h, net.w2) + net.b2[:, None])[..., :D]
        rms = ((pred - Y[..., :D]) ** 2).mean(-1).sqrt()  # s' - s and s' differ by s: same error
        rmse = float((rms * va_m).sum() / va_m.sum().clamp(min=1))
    for p in net.parameters():
        p.requires_grad_(False)
    return ActionModels(
        net,
        rmse,
        {
            "n_examples": len(obs),
            "n_val": int(val_np.sum()),
            "hidden": hidden,
            "val_mse_per_action": best_val.tolist(),
            "form": form,
        },
        form,
    )


class ModelStore:
    """A directory of named, weights-only action-model files with their provenance."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def path(self, name: str) -> Path:
        return self.root / f"{name}.pt"

    def save(self, name: str, models: ActionModels, trained_on: dict[str, Any]) -> Path:
        net = models.net
        meta = {
            **models.meta,
            "trained_on": trained_on,
            "val_rmse": models.val_rmse,
            "n_actions": net.n_actions,
            "n_in": net.n_in,
            "n_hidden": net.n_hidden,
            "n_out": net.n_out,
            "form": models.form,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "format": STORE_FORMAT,
        }
        state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        return atomic_save_torch(self.path(name), {"weights": state, "meta": meta})

    def load(self, name: str) -> ActionModels:
        ck = load_torch(self.path(name))
        try:
            m = ck["meta"]
            if m.get("format") != STORE_FORMAT:
                raise CheckpointError(f"{self.path(name)}: store format {m.get('format')} != {STORE_FORMAT}")
            net = PerActionMLP(m["n_actions"], m["n_in"], m["n_hidden"], m["n_out"], torch.Generator())
            net.load_state_dict(ck["weights"])
        except (KeyError, RuntimeError, TypeError) as e:
            raise CheckpointError(f"{self.path(name)}: not an action-model store entry: {e}") from None
        for p in net.parameters():
            p.requires_grad_(False)
        return ActionModels(net, float(m["val_rmse"]), dict(m), m.get("form", "residual"))

    def names(self) -> list[str]:
        return sorted(p.stem for p in self.root.glob("*.pt"))
