"""Numpy-only inference of the grasper Q-network (Robotic Grasper using Raspberry Pi §V-A), as it would run on a Raspberry Pi.

This file is self-contained (numpy is its only import, no teachbot, no torch): copy it and the
exported weights file to the Pi and run::

    from qpolicy import QPolicy
    policy = QPolicy.load("idk_policy.npz")
    action, q = policy.act(obs)        # obs: (N*N,) grayscale in [0, 1]

Weights file (``.npz``, written by :func:`teachbot.embedded.export.export_npz`, read without
pickle): ``W1`` (N^2, 40), ``b1`` (40,), ``W2`` (40, 40), ``b2``, ``W3`` (40, 8), ``b3`` (8,), stored
as float32 or float16 (float16 halves the file: 6,008 parameters are 24 KB as float32, 12 KB as
float16; inference always computes in float32), and ``meta`` = int64 [format, grid, n_actions,
idk_index, n_greedy] (n_greedy: 8 when the IDK output may be chosen, 7 for an epsilon-greedy net).

"I don't know" (§V-B2): when the IDK output has the highest value, :meth:`QPolicy.act` returns a
uniformly random action among the other seven (from the policy's own generator).

Bootstrapped heads (``idk_rule="heads"`` agents; an optional ``heads`` array [K, idk_agree,
idk_spread] in the file): ``W3`` is (40, K * 8), K stacked heads. The policy acts on the heads'
mean over the 7 real actions, a* = argmax; "I don't know" fires when fewer than ``idk_agree`` of
the heads have a* as their own greedy action, or (``idk_spread`` > 0) when the heads' standard
deviation of Q(s, a*) exceeds ``idk_spread``. K heads cost K times the last layer only.
"""

from __future__ import annotations

import numpy as np

FORMAT = 1


class QPolicy:
    """x (N^2,) -> argmax of Q = W3^T relu(W2^T relu(W1^T x + b1) + b2) + b3, IDK resolved."""

    def __init__(
        self,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
        grid: int,
        idk: int = 7,
        n_greedy: int = 8,
        seed: int | None = None,
        heads: int = 1,
        idk_agree: float = 0.6,
        idk_spread: float = 0.0,
    ):
        self.W = [np.ascontiguousarray(w, np.float32) for w in weights]
        self.b = [np.ascontiguousarray(b, np.float32) for b in biases]
        if len(self.W) != 3 or self.W[0].shape[0] != grid * grid:
            raise ValueError(f"expected 3 layers with {grid * grid} inputs, got {[w.shape for w in self.W]}")
        self.grid, self.idk, self.n_greedy = int(grid), int(idk), int(n_greedy)
        self.heads, self.idk_agree, self.idk_spread = int(heads), float(idk_agree), float(idk_spread)
        if self.heads < 1 or self.W[2].shape[1] % self.heads:
            raise ValueError(f"{self.W[2].shape[1]} outputs do not split into {heads} heads")
        self.n_actions = self.W[2].shape[1] // self.heads
        self.rng = np.random.default_rng(seed)
        self._h1 = np.empty(self.W[0].shape[1], np.float32)  # preallocated: no allocation per step
        self._h2 = np.empty(self.W[1].shape[1], np.float32)
        self._q = np.empty(self.W[2].shape[1], np.float32)
        self._m = np.empty(self.idk, np.float32)

    @classmethod
    def load(cls, path: str, seed: int | None = None) -> QPolicy:
        with np.load(path, allow_pickle=False) as z:
            meta = z["meta"]
            hd = z["heads"] if "heads" in z.files else np.array([1, 0.6, 0.0])
            if int(meta[0]) != FORMAT:
                raise ValueError(f"{path}: weights format {int(meta[0])}, this module reads {FORMAT}")
            return cls(
                [z["W1"], z["W2"], z["W3"]],
                [z["b1"], z["b2"], z["b3"]],
                grid=int(meta[1]),
                idk=int(meta[3]),
                n_greedy=int(meta[4]),
                seed=seed,
                heads=int(hd[0]),
                idk_agree=float(hd[1]),
                idk_spread=float(hd[2]),
            )

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q (K * 8,) for one observation (N^2,) in [0, 1] (K = 1 unless the file has heads).

        Returns an internal buffer: copy to keep it."""
        x = np.asarray(obs, np.float32).reshape(-1)
        np.dot(x, self.W[0], out=self._h1)
        self._h1 += self.b[0]
        np.maximum(self._h1, 0.0, out=self._h1)
        np.dot(self._h1, self.W[1], out=self._h2)
        self._h2 += self.b[1]
        np.maximum(self._h2, 0.0, out=self._h2)
        np.dot(self._h2, self.W[2], out=self._q)
        self._q += self.b[2]
        return self._q

    def greedy(self, obs: np.ndarray) -> int:
        """The network's choice, IDK included (index ``idk``)."""
        q = self.q_values(obs)
        if self.heads == 1:
            return int(np.argmax(q[: self.n_greedy]))
        qk = q.reshape(self.heads, self.n_actions)[:, : self.idk]  # heads x real actions
        np.add.reduce(qk, 0, out=self._m)  # the heads' mean, as numpy's mean computes it (faster)
        self._m /= self.heads
        a = int(self._m.argmax())
        agree = np.count_nonzero(qk.argmax(1) == a) / self.heads
        if agree < self.idk_agree or (self.idk_spread > 0 and float(qk[:, a].std()) > self.idk_spread):
            return self.idk
        return a

    def act(self, obs: np.ndarray) -> tuple[int, bool]:
        """(action to execute in 0..idk-1, whether it came from "I don't know")."""
        a = self.greedy(obs)
        if a == self.idk:
            return int(self.rng.integers(self.idk)), True
        return a, False
