"""Step-response metrics (seed 000 Fig. 9 analysis) on hand-made trajectories."""

from __future__ import annotations

import numpy as np

from teachbot.agents.pets.rollout import Episode, step_response


def _episode(xs: list[float], goal_x: float = 0.10) -> Episode:
    tool = np.array([[x, 0.0, 0.0] for x in xs])
    goal = np.array([goal_x, 0.0, 0.0])
    return Episode(np.linalg.norm(tool - goal, axis=1), tool, goal, 0.0)


def test_overshoot_and_settling_of_a_known_trajectory() -> None:
    # 0 -> 0.05 -> 0.125 (2.5 cm past the goal) -> 0.11 -> 0.10 -> 0.10
    m = step_response(_episode([0.0, 0.05, 0.125, 0.11, 0.10, 0.10]), band=0.02)
    assert abs(m["overshoot"] - 0.025) < 1e-12
    assert m["final_error"] == 0.0
    # distances: 0.10, 0.05, 0.025, 0.01, 0, 0 -> last step outside 2 cm is t = 2, settled from t = 3
    assert m["settling_steps"] == 3.0 and m["settled"] == 1.0


def test_a_response_that_never_settles_is_censored() -> None:
    m = step_response(_episode([0.0, 0.02, 0.04, 0.06]), band=0.02)  # ends 4 cm short
    assert m["overshoot"] == 0.0
    assert m["settled"] == 0.0 and m["settling_steps"] == 4.0  # T + 1 with T = 3 steps
    assert abs(m["final_error"] - 0.04) < 1e-12
