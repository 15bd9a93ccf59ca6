"""The perception system as an env component: frame -> state y_e(x), and the latent reward.

Teaching Real Robots §2.3: the env "load[s] a pre-trained embedding model to be used to get states out of
sensors' data"; §2.4: r(x) = -||y_e(x) - y_e(x_target)||^2 with the target a goal image the user
gives (or the last frame of a chosen demo).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from teachbot.perception.model import EmbeddingNet, load_model
from teachbot.perception.tcn import latent_reward
from teachbot.perception.triplets import to_tensor
from teachbot.perception.video import read_image, resize_frame


class LatentGoal:
    """An embedding model plus a goal embedding.

    ``encode(frames)`` takes (H, W, 3) or (B, H, W, 3) uint8 frames of any size (resized here);
    ``reward(y)`` is the vectorised latent reward for embeddings (..., E).
    """

    def __init__(self, model: EmbeddingNet, goal_image: np.ndarray | None):
        self.model = model.eval()
        self.size = model.cfg.image_size
        self.dim = model.cfg.embedding_dim
        self.goal = np.zeros(self.dim, np.float32)
        if goal_image is not None:
            self.set_goal(goal_image)

    def set_goal(self, goal_image: np.ndarray) -> np.ndarray:
        """Embed ``goal_image`` ((H, W, 3) uint8, any size) as the new goal; returns y_e(x_goal)."""
        self.goal_image = resize_frame(np.asarray(goal_image, np.uint8), self.size)
        self.goal = self.encode(self.goal_image)
        return self.goal

    @classmethod
    def from_files(cls, model_path: str | Path, goal_image: str | Path) -> LatentGoal:
        model = load_model(model_path)
        return cls(model, read_image(goal_image, model.cfg.image_size))

    @torch.no_grad()
    def encode(self, frames: np.ndarray) -> np.ndarray:
        f = np.asarray(frames, np.uint8)
        single = f.ndim == 3
        f = f[None] if single else f
        f = np.stack([resize_frame(x, self.size) for x in f])
        y = self.model(to_tensor(f)).numpy().astype(np.float32)
        return y[0] if single else y

    def reward(self, y: np.ndarray) -> np.ndarray:
        return latent_reward(y, self.goal).astype(np.float32)

    def torch_cost(self, y: torch.Tensor) -> torch.Tensor:
        """||y - y_goal||^2 (the state cost a planner minimises), batched over leading dims."""
        g = torch.as_tensor(self.goal, dtype=y.dtype, device=y.device)
        return (y - g).pow(2).sum(-1)
