"""``teachbot teach`` (issue 12): bad inputs give one clear error naming the file; a tiny run writes the report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teachbot.cli import main
from teachbot.perception.video import VideoError, moving_square_video, write_image, write_video
from teachbot.pipelines.teach import min_frames_for, read_goal_image


def run(capsys, *argv: str) -> tuple[int, str]:
    rc = main(["teach", *argv, "--no-progress"])
    return rc, capsys.readouterr().err


@pytest.fixture()
def goal(tmp_path):
    return write_image(tmp_path / "goal.png", np.full((90, 160, 3), 120, np.uint8))


def test_empty_folder_is_named(tmp_path, goal, capsys):
    (tmp_path / "empty").mkdir()
    rc, err = run(
        capsys, "--videos", str(tmp_path / "empty"), "--goal", str(goal), "--out", str(tmp_path / "o")
    )
    assert rc == 2 and "empty" in err and "holds no video file" in err and "Traceback" not in err


def test_short_video_is_named(tmp_path, goal, capsys):
    d = tmp_path / "v"
    write_video(d / "long.avi", moving_square_video(40, 32, seed=1))
    write_video(d / "short.avi", moving_square_video(5, 32, seed=2))
    rc, err = run(capsys, "--videos", str(d), "--goal", str(goal), "--out", str(tmp_path / "o"))
    assert rc == 2 and "short.avi" in err and f">= {min_frames_for(0.03)}" in err


@pytest.mark.parametrize(
    "name,content,why",
    [
        ("tiny.png", np.full((16, 16, 3), 9, np.uint8), "too small"),
        ("strip.png", np.full((40, 400, 3), 9, np.uint8), "aspect"),
        ("text.png", b"not an image", "cannot be read"),
        ("missing.png", None, "does not exist"),
    ],
)
def test_unusable_goal_image_is_named(tmp_path, capsys, name, content, why):
    d = tmp_path / "v"
    write_video(d / "a.avi", moving_square_video(40, 32, seed=1))
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        write_image(p, content)
    rc, err = run(capsys, "--videos", str(d), "--goal", str(p), "--out", str(tmp_path / "o"))
    assert rc == 2 and name in err and why in err, err


def test_goal_photo_of_another_aspect_is_centre_cropped(tmp_path):
    img = np.zeros((90, 160, 3), np.uint8)
    img[:, 35:125] = 200  # the centred 90x90 square is bright; the 35 px side bands are black
    write_image(tmp_path / "wide.png", img)
    g = read_goal_image(tmp_path / "wide.png", 32)
    assert g.shape == (32, 32, 3) and g.min() == 200  # only the centre square remains
    grey = tmp_path / "grey.png"
    import cv2

    cv2.imwrite(str(grey), np.full((64, 48), 77, np.uint8))  # one channel: converted to RGB
    assert read_goal_image(grey, 32).shape == (32, 32, 3)
    with pytest.raises(VideoError, match="too small"):
        read_goal_image(write_image(tmp_path / "t.png", np.zeros((8, 8, 3), np.uint8)), 32)


def test_16_bit_and_float_goal_images_are_scaled_to_8_bits(tmp_path):
    """A 16-bit PNG scales by 65535; a float TIFF (values in [0, 1]) by 255 — np.iinfo of a float
    dtype raised a traceback before."""
    import cv2

    cv2.imwrite(str(tmp_path / "g16.png"), np.full((64, 64, 3), 65535 // 2, np.uint16))
    assert abs(int(read_goal_image(tmp_path / "g16.png", 32).mean()) - 127) <= 1
    cv2.imwrite(str(tmp_path / "gf.tiff"), np.full((64, 64, 3), 0.25, np.float32))
    g = read_goal_image(tmp_path / "gf.tiff", 32)
    assert g.dtype == np.uint8 and abs(float(g.mean()) - 64) <= 1


#: a planner small enough for a test (the learner's settings are perception_arm's otherwise)
TINY_PETS = ["agent.population=10", "agent.elites=2", "agent.horizon=3", "agent.max_train_steps=20"]


@pytest.mark.slow
@pytest.mark.parametrize("learner", ["ddpg", "pets-head"])
def test_tiny_teach_writes_the_report(tmp_path, capsys, learner):
    from teachbot.perception.demos import make_demos

    make_demos(tmp_path / "demos", n=3, frames=36, size=32, seed=0, suffix=".avi", progress=False)
    out = tmp_path / "teach"
    sets = [a for kv in TINY_PETS for a in ("--learner-set", kv)] if learner != "ddpg" else []
    rc = main(
        [
            "teach", "--videos", str(tmp_path / "demos"), "--goal", str(tmp_path / "demos" / "goal.png"),
            "--out", str(out), "--steps", "60", "--embedding", "tcn", "--holdout", "1", "--eval-episodes", "1",
            "--set", "steps=3", "--set", "image_size=32", "--learner", learner, *sets, "--no-progress",
        ]
    )  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    for f in ("report.md", "report.json", "curves.png", "filmstrip.png", "goal.png", "perception/model.pt"):
        assert (out / f).is_file(), f
    s = json.loads((out / "report.json").read_text())
    assert s["learner"] == learner and (out / learner).is_dir()
    assert s["goal_xyz"] == pytest.approx([0.17, 0.0, 0.17]) and len(s["eval_step"]) >= 1
    assert 0.0 <= s["final_success_rate"] <= 1.0 and np.isfinite(s["final_distance_m"])
