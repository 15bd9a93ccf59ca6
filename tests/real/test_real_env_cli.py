"""arm-reach-rest env behaviour, the dataset format, and the record / deploy / serve-fake commands."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from teachbot.cli import main
from teachbot.datasets import DatasetWriter, load_dataset, load_episode, read_steps
from teachbot.registry import make_env
from teachbot.robots.base import RobotState

# `python -m teachbot.cli` would import cli twice (as __main__ and teachbot.cli); call main() instead
CLI = [sys.executable, "-c", "import sys; from teachbot.cli import main; sys.exit(main(sys.argv[1:]))"]


def test_same_spaces_as_arm_reach_and_fk_tool(arm_server):
    sim, rest = make_env("arm-reach"), make_env("arm-reach-rest", url=arm_server.url)
    assert rest.observation_space == sim.observation_space and rest.action_space == sim.action_space
    obs, _ = rest.reset(seed=3)
    obs_sim, _ = sim.reset(seed=3)
    np.testing.assert_array_equal(obs["desired_goal"], obs_sim["desired_goal"])  # same seed, same goal
    # the driven reset reaches the start pose to the server's settle tolerance
    np.testing.assert_allclose(obs["observation"][:4], obs_sim["observation"][:4], atol=0.01)
    from teachbot.robots.arm.kinematics import fk

    np.testing.assert_allclose(obs["achieved_goal"], fk(obs["observation"][:4].astype(float)), atol=1e-6)
    sim.close()
    rest.close()


def test_in_process_fake_is_reproducible_and_place_objects_runs_each_reset():
    seen = []
    a = make_env("arm-reach-rest", place_objects=lambda ctx: seen.append(ctx["goal"]))
    b = make_env("arm-reach-rest")
    try:
        for env in (a, b):
            env.action_space.seed(1)
        oa, _ = a.reset(seed=7)
        ob, _ = b.reset(seed=7)
        for _ in range(5):
            act = a.action_space.sample()
            ra, rb = a.step(act), b.step(act)
            np.testing.assert_array_equal(ra[0]["observation"], rb[0]["observation"])
        a.reset(seed=8)
        assert len(seen) == 2 and np.allclose(seen[0], oa["desired_goal"])
    finally:
        a.close()
        b.close()


def test_dataset_survives_a_torn_last_line(tmp_path):
    ds = DatasetWriter(tmp_path, fps=10)
    log = ds.episode({"who": "test"})
    for i in range(3):
        log.add(
            RobotState(np.full(2, i, float), np.zeros(2), np.ones(2)),
            frame=np.full((4, 4, 3), 9 * i, np.uint8),
        )
    with (log.path / "steps.jsonl").open("a") as f:
        f.write('{"i": 3, "positions": [3.0')  # a kill in the middle of a write
    ep = load_episode(log.path)  # never closed: read from steps.jsonl
    assert ep.meta["status"] == "recording" and ep.states["positions"].tolist() == [[0, 0], [1, 1], [2, 2]]
    assert ep.frames().shape == (3, 4, 4, 3) and int(ep.frames()[2, 0, 0, 0]) == 18
    log._f.close()
    log.closed = False
    log._f = (log.path / "steps.jsonl").open("a")
    log.close("ok")
    ep = load_episode(log.path)
    assert ep.meta["status"] == "ok" and ep.meta["n_steps"] == 3 and ep.states["currents"].shape == (3, 2)
    assert (tmp_path / "videos" / "episode_0000.mp4").is_file()
    assert len(load_dataset(tmp_path)) == 1


def test_record_cli_writes_frames_states_and_videos(tmp_path, arm_server):
    import cv2

    video = tmp_path / "cam.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (32, 24))
    for i in range(30):
        w.write(np.full((24, 32, 3), 8 * i, np.uint8))
    w.release()
    out = tmp_path / "demos"
    rc = main(
        [
            "record",
            "--robot",
            arm_server.url,
            "--camera",
            str(video),
            "--out",
            str(out),
            "--episodes",
            "2",
            "--steps",
            "15",
            "--hz",
            "30",
            "--drive",
            "ik",
        ]
    )
    assert rc == 0
    eps = load_dataset(out)
    assert [e.meta["status"] for e in eps] == ["ok", "ok"]
    e = eps[0]
    assert e.states["positions"].shape == (15, 4) and e.states["currents"].shape == (15, 4)
    assert np.all(np.diff(e.states["t"]) > 0) and len(e.frame_files) == 15
    # the scripted IK demo moves the arm (at most 0.05 rad per joint per tick)
    assert np.abs(np.diff(e.states["positions"], axis=0)).max() <= 0.05 + 0.01
    assert np.ptp(e.states["positions"], axis=0).max() > 0.2
    from teachbot.perception.video import read_folder

    videos, names = read_folder(out / "videos", size=16)
    assert names == ["episode_0000.mp4", "episode_0001.mp4"] and videos[0].shape == (15, 16, 16, 3)


def test_record_stops_and_keeps_data_when_the_robot_fails(tmp_path, arm_server):
    from teachbot.commands.record import record
    from teachbot.robots.arm.rest import RestArm
    from teachbot.robots.base import RobotError

    arm = RestArm(arm_server.url, read_retries=1, backoff_s=0.01)
    arm.connect()
    calls = {"n": 0}
    real_read = arm.read

    def read():
        calls["n"] += 1
        if calls["n"] == 8:
            arm_server.faults(error_rate=1.0, paths=["/state"])
        return real_read()

    arm.read = read
    with pytest.raises(RobotError, match="HTTP 500"):
        record(arm, None, tmp_path, episodes=1, steps=50, duration=None, hz=100, max_age=1.0)
    rows = read_steps(tmp_path / "episode_0000")
    meta = json.loads((tmp_path / "episode_0000" / "meta.json").read_text())
    assert meta["status"] == "error" and "HTTP 500" in meta["reason"] and len(rows) == 7
    assert arm_server.stats()["stops"] >= 1
    arm.close()


def test_deploy_cli_ik_on_the_fake_server(tmp_path, arm_server, capsys):
    out = tmp_path / "dep"
    rc = main(["deploy", "ik", "--robot", arm_server.url, "--episodes", "3", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "robot" / "deploy.json").read_text())
    assert res["n"] == 3 and len(res["episodes"]) == 3
    # analytic IK moving to completion on the perturbed arm: every sampled goal within 4 cm
    assert res["success_rate"] == 1.0
    report = (out / "report.md").read_text()
    assert "| goal point |" in report and report.count("\n| ") >= 4
    r0 = res["episodes"][0]
    np.testing.assert_allclose(np.subtract(r0["goal"], r0["achieved"]), r0["error"])
    assert main(["deploy", str(tmp_path / "nope"), "--robot", arm_server.url]) == 2


def test_deploy_cli_reports_a_dead_robot_in_one_line(tmp_path, capsys):
    rc = main(["deploy", "ik", "--robot", "http://127.0.0.1:9", "--episodes", "1", "--out", str(tmp_path)])
    assert rc == 1
    assert "robot error: RobotTimeout" in capsys.readouterr().err


def test_serve_fake_refuses_public_bind_without_token():
    r = subprocess.run(
        [*CLI, "robot", "serve-fake", "--host", "0.0.0.0"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "without --token" in r.stderr


def test_camera_reads_the_fake_servers_mjpeg_stream_url(arm_server):
    """The stream-URL source over real HTTP: OpenCV decodes the server's MJPEG renders of the arm."""
    import time

    from teachbot.robots.camera import BufferlessCamera

    with BufferlessCamera(arm_server.url + "/camera.mjpg?fps=10&w=80&h=60") as cam:
        frame, ts = cam.read_latest(timeout=15.0)
        assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8 and frame.std() > 1.0  # a picture
        time.sleep(0.5)
        frame2, ts2 = cam.read_latest(max_age=1.0, timeout=5.0)
        assert ts2 > ts and cam.stats()["grabbed"] >= 2
    t = time.monotonic()
    assert not cam.running and time.monotonic() - t < 0.1


def test_deploy_statistics_against_known_values():
    from teachbot.commands.deploy import error_table, fisher_p, wilson
    from teachbot.robots.arm.ik_policy import IKPolicy

    lo, hi = wilson(8, 10)  # Wilson score interval of 8/10 (hand-computed: 0.4902, 0.9433)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    # Fisher exact, 10/10 vs 5/10: p = 2 * C(10,5) C(10,10) / C(20,15) = 2 * 252 / 15504
    assert fisher_p({"success_rate": 1.0, "n": 10}, {"success_rate": 0.5, "n": 10}) == pytest.approx(
        2 * 252 / 15504, rel=1e-9
    )
    row = {"goal": [-0.096, -0.0275, 0.253], "achieved": [-0.1016, -0.0324, 0.2102]}
    row["error"] = list(np.subtract(row["goal"], row["achieved"]))
    t = error_table([row], None, 3)  # seed 001 Table 4.2, first row: error 0.0056 0.0049 0.0428
    assert "| -0.0960 -0.0275 0.2530 | -0.1016 -0.0324 0.2102 | 0.0056 0.0049 0.0428 |" in t
    from teachbot.robots.arm.kinematics import fk, ik

    q0 = np.array([0.0, -1.05, 0.35, 0.70])
    goal = fk(np.array([0.3, -0.6, 0.2, 0.5]))
    a = IKPolicy(0.1).act({"observation": np.r_[q0, np.zeros(4)], "desired_goal": goal})
    q_star, ok = ik(goal, q_ref=q0)
    # the one IK baseline (robots/arm/ik_policy.py): gain 0.5 towards the solution nearest HOME (= q0)
    assert ok and np.allclose(a, np.clip(0.5 * (q_star - q0) / 0.1, -1, 1))


def test_rest_path_with_sim_timing_reproduces_arm_reach_exactly():
    """Nominal arm, one control period per move, jump reset: HTTP adds nothing to the dynamics."""
    from teachbot.robots.arm.ik_policy import IKPolicy

    a, b = make_env("arm-reach"), make_env("arm-reach-rest", move_ticks=1)
    try:
        assert b.unwrapped.task.action_scale == a.unwrapped.task.action_scale
        oa, _ = a.reset(seed=5)
        ob, _ = b.reset(seed=5)
        policy = IKPolicy(a.unwrapped.task.action_scale)
        for _ in range(15):
            act = policy.act(oa)
            oa, ra, *_ = a.step(act)
            ob, rb, *_ = b.step(act)
            np.testing.assert_array_equal(oa["observation"], ob["observation"])
            np.testing.assert_allclose(oa["achieved_goal"], ob["achieved_goal"], atol=1e-7)  # FK vs site
            assert ra == rb
    finally:
        a.close()
        b.close()
