import numpy as np
import pytest


@pytest.fixture
def arm_goal_obs() -> list[dict[str, np.ndarray]]:
    """Three seeded observations of the 4-joint arm's goal env (8-d state, 3-d goals) at the fixed
    goal: the MPC steps the planner equivalence tests replay."""
    rng = np.random.default_rng(0)
    return [
        {
            "observation": rng.normal(size=8).astype(np.float32),
            "achieved_goal": rng.normal(size=3).astype(np.float32) * 0.2,
            "desired_goal": np.array([0.17, 0.0, 0.17], np.float32),
        }
        for _ in range(3)
    ]
