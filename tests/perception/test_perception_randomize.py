"""make-demos --randomize (issue 12): each option changes the rendered frames, and draws are seeded."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teachbot.perception.demos import ArmCamera, Randomization, make_demos
from teachbot.robots.arm.model import HOME
from teachbot.robots.arm.sim import SimArm

NONE = Randomization(appearance=False, camera_shift=0.0, camera_degrees=0.0, distractors=0)


def frame(r: Randomization | None, seed: int = 0) -> np.ndarray:
    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, 48)
    if r is not None:
        cam.randomize(r, np.random.default_rng(seed))
    robot.reset(HOME)
    return cam().astype(int)


@pytest.fixture(scope="module")
def clean() -> np.ndarray:
    return frame(None)


def test_no_option_leaves_the_frame_as_it_is(clean):
    assert np.array_equal(frame(NONE), clean)


@pytest.mark.parametrize(
    "option",
    [
        {"appearance": True},
        {"camera_shift": 0.03},
        {"camera_degrees": 3.0},
        {"distractors": 5},
    ],
)
def test_each_option_changes_the_frame(clean, option):
    from dataclasses import replace

    f = frame(replace(NONE, **option))
    assert np.abs(f - clean).mean() > 0.2, option  # mean abs change of the 0-255 pixels


def test_randomization_is_seeded(clean):
    a, b, c = frame(Randomization(), 1), frame(Randomization(), 1), frame(Randomization(), 2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_goal_marker_stays_hidden_under_randomization():
    robot = SimArm()
    robot.connect()
    cam = ArmCamera(robot, 32)
    cam.randomize(Randomization(), np.random.default_rng(0))
    gid = cam._marker
    assert gid >= 0 and robot.model.geom_rgba[gid, 3] == 0.0


def test_bad_randomization_values_are_named():
    with pytest.raises(ValueError, match="distractors"):
        Randomization(distractors=-1)


def test_make_demos_randomize_keeps_starts_and_records_views(tmp_path):
    info0 = make_demos(tmp_path / "a", n=2, frames=4, size=32, seed=3, suffix=".avi", progress=False)
    info1 = make_demos(
        tmp_path / "b",
        n=2,
        frames=4,
        size=32,
        seed=3,
        suffix=".avi",
        progress=False,
        randomize=Randomization(),
    )
    assert info1["starts"] == info0["starts"]  # its own random stream: same starts as the clean set
    views = json.loads((tmp_path / "b" / "demos.json").read_text())["views"]
    assert len(views) == 2 and views[0] != views[1]
    assert info1["randomize_seed"] == 3 and info0["randomize"] is None
