"""her-reach / sim2real experiment plumbing: options, the reach_all helper, Table 4.2 report layout."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.experiments.base import SeedResult
from teachbot.experiments.her_reach import HerReach
from teachbot.experiments.sim2real import CONDITIONS, Sim2Real, reach_all
from teachbot.registry import make_env


def test_unknown_options_fail_clearly():
    with pytest.raises(ValueError, match="unknown experiment option.*epoch"):
        HerReach(epoch="3")
    with pytest.raises(ValueError, match="at least 3"):
        Sim2Real(goals="2")
    assert HerReach(epochs="5").epochs == 5  # --set values arrive as strings


def test_reach_with_ik_policy_lands_on_goal():
    """The analytic-IK baseline reaches an Eq. 4.1 goal on the sim arm to well under the 4 cm
    success radius (the arm helper measured ~0.2 cm); a wrong goal hand-off in reach_all() (goal i to
    episode i, through the rollout loop's per-episode options) would not."""
    from teachbot.robots.arm.ik_policy import IKPolicy

    env = make_env("arm-reach")
    goals = np.array([[0.15, 0.08, 0.16], [0.1, -0.12, 0.2]])
    achieved = reach_all(env, IKPolicy(), goals, seed=1)
    assert achieved.shape == (2, 3) and np.all(np.linalg.norm(achieved - goals, axis=1) < 0.01)
    env.close()


def test_table_4_2_layout():
    goals = [[0.1, 0.0, 0.2], [0.0, 0.1, 0.2], [0.2, 0.0, 0.1]]
    table = {"goals": goals}
    for c in CONDITIONS:
        for where in ("sim", "real"):
            off = 0.01 if c != "ik" else 0.001
            table[f"{c}/{where}/achieved"] = (np.array(goals) - off).tolist()
    r = SeedResult(extra={"table": table, "train_steps": 100, "gradient_steps_per_episode": 5})
    md = Sim2Real().report_extra([r], None)  # type: ignore[arg-type]
    assert "| 0.1000 0.0000 0.2000 | 0.0900 -0.0100 0.1900 | 0.0100 0.0100 0.0100 |" in md
    assert "| ik | real | 0.10 | 0.10 | 0.10 | 0.17 |" in md  # 0.1 cm per axis, sqrt(3) * 0.1 cm
