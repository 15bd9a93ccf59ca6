"""The demo's config (configs/arm-reach-demo.toml): the arm preset plus the base-facing cost, the
same evaluation numbers from the same command, and the yaw term's arithmetic."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from teachbot.agents.base import build_agent
from teachbot.agents.pets.agent import YAW_SLACK
from teachbot.agents.pets.presets import PRESETS
from teachbot.config import ConfigError
from teachbot.registry import make_env
from teachbot.train import Trainer

ROOT = Path(__file__).resolve().parents[2]
DEMO = tomllib.loads((ROOT / "configs" / "arm-reach-demo.toml").read_text())
RESULTS = ROOT / "benchmarks" / "results" / "demo.json"


def test_demo_is_the_arm_preset_with_the_yaw_cost():
    assert (DEMO["run"]["env"], DEMO["run"]["agent"]) == ("arm-reach", "pets")
    agent = DEMO["agent"]
    assert {k: agent[k] for k in PRESETS["arm"]} == PRESETS["arm"]
    assert agent["yaw_cost"] > 0 and DEMO["env"]["goal_mode"] == "sphere"
    assert DEMO["trainer"]["eval_episodes"] == 20 and DEMO["trainer"]["eval_videos"] >= 1


def _demo_overrides(**small):
    ov = {**DEMO["trainer"], **{f"agent.{k}": v for k, v in DEMO["agent"].items()}}
    ov.update({f"env.{k}": v for k, v in DEMO["env"].items()})
    ov.update(progress=False, eval_videos=0, **small)
    return ov


def test_same_command_same_evaluation(tmp_path):
    """Two runs of the demo's settings (shortened) give identical evaluation figures, bit for bit."""
    small = {
        "steps": 100,
        "eval_episodes": 2,
        "agent.population": 20,
        "agent.elites": 4,
        "agent.horizon": 3,
        "agent.iterations": 2,
        "agent.max_train_steps": 20,
    }
    rows = []
    for k in range(2):
        Trainer("arm-reach", "pets", tmp_path / f"r{k}", _demo_overrides(**small)).train()
        rows.append(list(csv.DictReader((tmp_path / f"r{k}" / "eval.csv").open())))
    assert rows[0] == rows[1] and rows[0][-1]["final_distance_mean"] not in ("", "nan")
    report = (tmp_path / "r0" / "report.md").read_text()
    first_screen = report.split("## Settings")[0]
    for words in (
        "success",
        "mean final distance",
        "worst final distance",
        "wall time",
        "learning_curve.png",
    ):
        assert words in first_screen


def _agent(yaw_cost: float, frame: str = "arm_yaw"):
    env = make_env("arm-reach", goal_mode="sphere")
    over = {"hidden": 16, "layers": 1, "state_frame": frame, "yaw_cost": yaw_cost, "threads": 1}
    return build_agent("pets", env.observation_space, env.action_space, over, 0), env


def test_yaw_cost_adds_the_base_facing_term_only_beyond_the_slack():
    goal = np.array([-0.2, 0.0, 0.15], np.float32)  # straight behind the arm: azimuth pi
    obs = {"desired_goal": goal}
    plain, yawed = _agent(0.0)[0]._cost(obs), _agent(1.0)[0]._cost(obs)
    states = torch.zeros(3, 11)
    states[:, 8] = 0.2  # rho: the tool 20 cm out, in the arm's frame
    states[:, 10] = 0.15
    states[:, 0] = torch.tensor([0.0, math.pi - 0.1, math.pi / 2])  # base angle q1
    a = torch.zeros(3, 4)
    extra = yawed(states, a) - plain(states, a)
    rho_g = 0.2
    want = rho_g * torch.clamp((states[:, 0] - math.pi).abs() - YAW_SLACK, min=0.0)
    assert torch.allclose(extra, want, atol=1e-6)
    assert extra[1] == 0.0 and extra[0] > extra[2] > 0  # facing it: nothing; facing away: most


def test_yaw_cost_needs_the_arm_frame():
    with pytest.raises(ConfigError, match="yaw_cost"):
        _agent(1.0, frame="raw")


def test_results_file_has_the_ten_seed_figures_when_present():
    if not RESULTS.is_file():
        pytest.skip("benchmarks/results/demo.json not written yet (python benchmarks/bench_demo.py)")
    d = json.loads(RESULTS.read_text())
    s = d["summary"]
    assert s["seeds"] == list(range(10)) and len(d["per_seed"]) == 10
    for k in ("success", "final_cm_mean", "final_cm_max", "wall_s", "cpu_s"):
        assert s[k]["min"] <= s[k]["median"] <= s[k]["max"]
