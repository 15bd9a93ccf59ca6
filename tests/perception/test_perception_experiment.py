"""The perception-arm experiment runs both agents end to end on a tiny budget and reports true errors."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.experiments.perception_arm import PerceptionArm
from teachbot.perception.demos import make_demos
from teachbot.perception.model import EmbeddingConfig, build_model, save_model


@pytest.mark.slow
def test_perception_arm_tiny_run(tmp_path):
    make_demos(tmp_path / "demos", n=1, frames=5, size=32, seed=0, suffix=".avi", progress=False)
    save_model(tmp_path / "m.pt", build_model(EmbeddingConfig(image_size=32, embedding_dim=8), seed=0))
    exp = PerceptionArm(
        model=str(tmp_path / "m.pt"),
        goal_image=str(tmp_path / "demos" / "goal.png"),
        steps="60",
        eval_every="60",
        eval_episodes="1",
        learning_starts="50",
    )
    res = exp.run_seed(0, tmp_path / "out", quick=True)
    for agent in ("pets", "ddpg"):
        s = res.scalars[agent]
        assert 0.0 < s["final_distance_m"] < 1.0  # a true tool-goal distance in metres, from goal.json
        assert s["final_eval_return"] < 0 and np.isfinite(s["last5_episode_return"])
        assert res.curves[agent]["episode_return"].x == [50.0, 60.0]  # a 50-step episode, then the cut one
    with pytest.raises(ValueError, match="model"):
        PerceptionArm().run_seed(0, tmp_path / "x")
