"""Issue 20 (2): ``record`` and ``deploy`` write a LeRobotDataset v3.0 with ``--format lerobot``."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip(
    "pyarrow", reason="pyarrow is the optional [lerobot] extra (scripts/setup.sh installs it)"
)
pytest.importorskip("av", reason="PyAV is the optional [video]/[lerobot] extra")

from teachbot.cli import main  # noqa: E402
from teachbot.datasets import load_dataset, read_steps  # noqa: E402
from teachbot.lerobot_format import read_lerobot_dataset, transitions  # noqa: E402

KEY = "observation.images.camera"


def _camera(path, n=16):
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (32, 24))
    for i in range(n):
        w.write(np.full((24, 32, 3), 15 * i, np.uint8))
    w.release()
    return path


def _record(arm_server, tmp_path, out, *extra):
    argv = ["record", "--robot", arm_server.url, "--camera", str(_camera(tmp_path / "cam.avi"))]
    argv += ["--out", str(out), "--episodes", "2", "--steps", "10", "--hz", "30", "--drive", "ik"]
    return main(argv + list(extra))


def test_record_format_lerobot(tmp_path, arm_server, capsys):
    out = tmp_path / "demos"
    assert _record(arm_server, tmp_path, out, "--format", "lerobot", "--task", "reach") == 0
    assert "wrote LeRobotDataset v3.0 (2 episode(s))" in capsys.readouterr().out
    lr = out / "lerobot"
    info = json.loads((lr / "meta/info.json").read_text())
    assert info["fps"] == 30 and isinstance(info["fps"], int) and info["robot_type"] == "openmanipulator-x"
    back = read_lerobot_dataset(lr)
    eps = load_dataset(out)  # the crash-safe episode folders are still written
    assert [len(e["state"]) for e in back] == [10, 10] and len(eps) == 2
    for b, e in zip(back, eps, strict=True):
        np.testing.assert_allclose(b["state"], e.states["positions"], atol=1e-6)
        # --drive ik: the action is the commanded (safety-filtered) target, not the next reading
        np.testing.assert_allclose(b["action"], e.states["target"], atol=1e-6)
        assert b["tasks"] == ["reach"] and b[KEY].shape == (10, 24, 32, 3)
        np.testing.assert_allclose(b[KEY].mean(axis=(1, 2, 3)), e.frames().mean(axis=(1, 2, 3)), atol=4)
    # a second run into the same folder is refused before anything is recorded
    capsys.readouterr()
    assert _record(arm_server, tmp_path, out, "--format", "lerobot") == 2
    err = capsys.readouterr().err
    assert str(lr) in err and "already holds a LeRobot dataset" in err
    assert len(load_dataset(out)) == 2 and read_lerobot_dataset(lr, video=False)[0]["tasks"] == ["reach"]
    # into a new folder: only this run's episodes (2 of the 4 now in OUT)
    assert (
        _record(arm_server, tmp_path, out, "--format", "lerobot", "--lerobot-out", str(tmp_path / "lr2")) == 0
    )
    assert len(load_dataset(out)) == 4 and len(read_lerobot_dataset(tmp_path / "lr2", video=False)) == 2


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--format", "lerobot", "--hz", "7.5"], "--hz 7.5"),
        (["--lerobot-out", "somewhere"], "--lerobot-out 'somewhere'"),
        (["--format", "lerobot", "--lerobot-out", "FILE"], "is not an empty folder"),
    ],
)
def test_record_format_errors_name_the_value_and_record_nothing(tmp_path, arm_server, capsys, extra, named):
    (tmp_path / "FILE").write_text("user data")
    extra = [str(tmp_path / "FILE") if x == "FILE" else x for x in extra]
    out = tmp_path / "demos"
    assert _record(arm_server, tmp_path, out, *extra) == 2
    err = capsys.readouterr().err
    assert named in err and err.count("\n") == 1
    assert not out.exists() and (tmp_path / "FILE").read_text() == "user data"


def test_deploy_format_lerobot(tmp_path, arm_server):
    out = tmp_path / "dep"
    argv = [
        "deploy",
        "ik",
        "--robot",
        arm_server.url,
        "--episodes",
        "2",
        "--out",
        str(out),
        "--format",
        "lerobot",
    ]
    assert main(argv + ["--task", "reach the goal"]) == 0
    lr = out / "robot" / "lerobot"
    info = json.loads((lr / "meta/info.json").read_text())
    assert info["fps"] == 20 and "observation.images.camera" not in info["features"]
    back = read_lerobot_dataset(lr)
    res = json.loads((out / "robot" / "deploy.json").read_text())
    for b, r in zip(back, res["episodes"], strict=True):
        rows = read_steps(out / "robot" / r["folder"])
        assert len(b["state"]) == len(rows) - 1 == r["steps"]  # the final state is not a frame
        np.testing.assert_allclose(b["state"], [x["positions"] for x in rows[:-1]], atol=1e-6)
        np.testing.assert_allclose(b["action"], [x["action"] for x in rows[1:]], atol=1e-6)
        np.testing.assert_allclose(b["reward"], [x["reward"] for x in rows[1:]], atol=1e-6)
        assert (
            np.isclose(b["reward"].sum(), r["ret"], atol=1e-4) and b["done"][-1] and not b["done"][:-1].any()
        )
    tr = transitions(back)
    assert len(tr["obs"]) == sum(len(b["state"]) - 1 for b in back)


def test_deploy_ik_baseline_writes_two_lerobot_datasets(tmp_path, arm_server, capsys):
    from teachbot.train import Trainer

    run = tmp_path / "run"
    Trainer(
        "arm-reach", "random", run, {"steps": 20, "eval_every": 0, "eval_episodes": 1, "progress": False}
    ).train()
    argv = [
        "deploy",
        str(run),
        "--robot",
        arm_server.url,
        "--episodes",
        "1",
        "--ik-baseline",
        "--format",
        "lerobot",
    ]
    assert main(argv + ["--out", str(tmp_path / "d"), "--lerobot-out", str(tmp_path / "x")]) == 2
    assert "--lerobot-out" in capsys.readouterr().err and not (tmp_path / "d").exists()
    assert main(argv + ["--out", str(tmp_path / "d")]) == 0
    policy = read_lerobot_dataset(tmp_path / "d/robot/lerobot")
    ik = read_lerobot_dataset(tmp_path / "d/robot-ik/lerobot")
    assert len(policy) == len(ik) == 1
    # the same goal (same seeds), two controllers: the logged actions are each one's own
    rows = read_steps(
        tmp_path
        / "d/robot-ik"
        / json.loads((tmp_path / "d/robot-ik/deploy.json").read_text())["episodes"][0]["folder"]
    )
    np.testing.assert_allclose(ik[0]["action"], [r["action"] for r in rows[1:]], atol=1e-6)
    assert not np.allclose(
        policy[0]["action"][: len(ik[0]["action"])], ik[0]["action"][: len(policy[0]["action"])]
    )
