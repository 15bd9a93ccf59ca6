"""The PETS planner presets have one home (agents/pets/presets.py); configs spell the same values."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from teachbot.agents.pets.agent import PETSConfig
from teachbot.agents.pets.presets import PAPER, PLANNER_KEYS, PRESETS, REALTIME, config, preset

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_realtime_is_the_agents_defaults_and_paper_is_pets_reacher():
    d = PETSConfig()
    assert REALTIME == {k: getattr(d, k) for k in PLANNER_KEYS}
    # Chua et al. 2018, App. A (reacher): 20 particles, H 25, CEM 400 / 40 elites x 5 iterations
    assert (
        PAPER["particles"],
        PAPER["horizon"],
        PAPER["population"],
        PAPER["elites"],
        PAPER["iterations"],
    ) == (
        20,
        25,
        400,
        40,
        5,
    )
    assert config("paper").horizon == 25 and config("realtime") == d


@pytest.mark.parametrize(
    "name,file", [("arm", "arm-reach-pets.toml"), ("paper", "arm-reach-pets-paper.toml")]
)
def test_configs_agree_with_the_presets(name, file):
    agent = tomllib.loads((CONFIGS / file).read_text())["agent"]
    assert {k: agent[k] for k in PRESETS[name]} == PRESETS[name]


def test_arm_preset_is_the_realtime_planner_with_the_tuned_model():
    arm = PRESETS["arm"]
    assert {k: arm[k] for k in PLANNER_KEYS} == REALTIME
    assert (arm["state_frame"], arm["hidden"], arm["layers"]) == ("arm_yaw", 128, 3)
    assert config("arm").state_frame == "arm_yaw"


def test_unknown_preset_is_a_clear_error():
    with pytest.raises(ValueError, match="'fast'.*realtime, paper"):
        preset("fast")
