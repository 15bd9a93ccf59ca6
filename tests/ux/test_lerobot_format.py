"""Issue 20 (2): LeRobotDataset v3.0 written and read back, on tiny datasets made here."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip(
    "pyarrow", reason="pyarrow is the optional [lerobot] extra (scripts/setup.sh installs it)"
)
pytest.importorskip("av", reason="PyAV is the optional [video]/[lerobot] extra")

from teachbot.lerobot_format import (  # noqa: E402
    LeRobotFormatError,
    read_lerobot_dataset,
    transitions,
    write_lerobot_dataset,
)

KEY = "observation.images.camera"


def _episodes():
    rng = np.random.default_rng(0)
    eps = []
    for t_len in (5, 7):
        frames = np.zeros((t_len, 24, 32, 3), np.uint8)
        frames[..., 0] = (30 * np.arange(t_len))[:, None, None]  # red ramps 0, 30, 60, ... per frame
        frames[..., 1] = 100
        eps.append(
            {
                "state": rng.normal(size=(t_len, 4)),
                "action": rng.normal(size=(t_len, 3)),
                "reward": -np.ones(t_len),
                "frames": frames,
            }
        )
    return eps


def test_round_trip_of_the_v3_layout(tmp_path):
    eps = _episodes()
    root = write_lerobot_dataset(tmp_path / "ds", eps, fps=10, task="reach", robot_type="openmanipulator-x")
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == 12 and info["total_episodes"] == 2
    assert info["features"]["action"]["shape"] == [3] and info["features"][KEY]["dtype"] == "video"
    assert (root / "data/chunk-000/file-000.parquet").is_file()
    assert (root / f"videos/{KEY}/chunk-000/file-000.mp4").is_file()
    back = read_lerobot_dataset(root)
    for a, b in zip(eps, back, strict=True):
        np.testing.assert_array_equal(b["state"], a["state"].astype(np.float32))
        np.testing.assert_array_equal(b["action"], a["action"].astype(np.float32))
        assert b["tasks"] == ["reach"] and b["done"][-1] and not b["done"][:-1].any()
        # episode 1 starts at 0.5 s of the shared mp4: its frames are its own (red 0, 30, 60, ...)
        red = b[KEY][..., 0].astype(float).mean(axis=(1, 2))
        np.testing.assert_allclose(red, 30 * np.arange(len(a["state"])), atol=4)
    tr = transitions(back)
    assert tr["obs"].shape == (10, 4) and tr["reward"].tolist() == [-1.0] * 10
    np.testing.assert_array_equal(tr["next_obs"][0], back[0]["state"][1])
    with pytest.raises(LeRobotFormatError, match="already holds"):
        write_lerobot_dataset(root, eps, fps=10)


def test_record_dataset_to_lerobot(tmp_path, capsys):
    from teachbot.cli import main
    from teachbot.datasets import DatasetWriter

    w = DatasetWriter(tmp_path / "rec", fps=10)
    for n in (4, 6):
        with w.episode({"robot": "fake"}) as ep:
            for i in range(n):
                frame = np.full((16, 20, 3), 20 * i, np.uint8)
                ep.add(frame=frame, frame_t=0.1 * i, positions=[0.1 * i, -0.1 * i, 0.0, 0.5])
    assert main(["dataset", "to-lerobot", str(tmp_path / "rec"), str(tmp_path / "lr"), "--task", "demo"]) == 0
    back = read_lerobot_dataset(tmp_path / "lr")
    assert [len(e["state"]) for e in back] == [4, 6]
    np.testing.assert_allclose(back[1]["state"][:, 0], 0.1 * np.arange(6), atol=1e-6)
    # action = the next step's positions (the last repeats)
    np.testing.assert_allclose(back[1]["action"][:-1], back[1]["state"][1:], atol=1e-6)
    np.testing.assert_allclose(back[0][KEY].mean(axis=(1, 2, 3)), 20 * np.arange(4), atol=4)
    assert main(["dataset", "show-lerobot", str(tmp_path / "lr")]) == 0
    # a second conversion into the same folder, or a folder that is no dataset: one line, exit 2
    assert main(["dataset", "to-lerobot", str(tmp_path / "rec"), str(tmp_path / "lr")]) == 2
    assert main(["dataset", "show-lerobot", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-2].endswith("lr already holds a LeRobot dataset (meta/info.json)")
    assert err[-1].endswith("rec: no meta/info.json (not a LeRobot dataset)")


def test_odd_frames_non_integer_fps_and_folders_that_are_not_new(tmp_path):
    eps = _episodes()
    for e in eps:
        e["frames"] = e["frames"][:, :23, :31]  # odd: the mp4 pads one row and one column
    root = write_lerobot_dataset(tmp_path / "odd", eps, fps=10)
    info = json.loads((root / "meta/info.json").read_text())
    back = read_lerobot_dataset(root)
    assert info["features"][KEY]["shape"] == [24, 32, 3] == list(back[0][KEY].shape[1:])
    with pytest.raises(LeRobotFormatError, match=r"fps 12\.5: a LeRobotDataset needs a positive integer fps"):
        write_lerobot_dataset(tmp_path / "f", eps, fps=12.5)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    with pytest.raises(LeRobotFormatError, match="is not an empty folder"):
        write_lerobot_dataset(tmp_path / "full", eps, fps=10)
    assert [p.name for p in (tmp_path / "full").iterdir()] == ["notes.txt"]
    (tmp_path / "empty").mkdir()
    assert read_lerobot_dataset(write_lerobot_dataset(tmp_path / "empty", eps, fps=10), video=False)


def test_a_failed_write_leaves_no_folder(tmp_path):
    eps = _episodes()
    eps[1]["frames"] = eps[1]["frames"][:3]  # 7 states but 3 frames: refused mid-write
    with pytest.raises(LeRobotFormatError, match="episode 1: 7 states but 3 frames"):
        write_lerobot_dataset(tmp_path / "ds", eps, fps=10)
    assert list(tmp_path.iterdir()) == []  # neither the dataset nor its hidden temporary sibling
