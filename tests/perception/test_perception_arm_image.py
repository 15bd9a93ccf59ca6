"""Sim-arm demos and the arm-reach-image env: latent reward, true error, goal files, cheap default build."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from teachbot.perception.demos import make_demos, min_jerk
from teachbot.perception.model import EmbeddingConfig, build_model, save_model
from teachbot.perception.video import read_folder, read_image
from teachbot.registry import make_env


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    info = make_demos(out, n=2, frames=25, size=32, seed=3, suffix=".avi", progress=False)
    return out, info


def test_min_jerk_profile():
    s = min_jerk(5)  # tau = 0, .25, .5, .75, 1
    assert s == pytest.approx([0.0, 0.103515625, 0.5, 0.896484375, 1.0])


def test_make_demos_writes_videos_goal_and_metadata(demos):
    out, info = demos
    videos, names = read_folder(out, size=32)
    assert names == ["demo_000.avi", "demo_001.avi"] and all(v.shape == (25, 32, 32, 3) for v in videos)
    assert max(info["final_error_m"]) < 0.01  # the scripted motion ends at the goal (servo lag < 1 cm)
    goal = read_image(out / "goal.png", 32).astype(int)
    for v in videos:  # the picture changes along the demo (the arm is small in the frame: few pixels move)
        assert np.abs(v[0].astype(int) - v[-1]).mean() > 1.5
        assert np.abs(v[-1].astype(int) - goal).mean() < 6  # near the goal render, up to MJPG loss
    assert not np.allclose(info["starts"][0], info["starts"][1])  # varied starts
    g = json.loads((out / "goal.json").read_text())
    assert g["goal_xyz"] == pytest.approx([0.17, 0.0, 0.17])
    assert json.loads((out / "demos.json").read_text())["videos"] == names


def test_default_env_builds_fast_and_is_finite():
    t0 = time.perf_counter()
    with pytest.warns(UserWarning, match="untrained"):
        env = make_env("arm-reach-image")
    assert time.perf_counter() - t0 < 1.0  # rendering starts lazily at the first reset
    obs, _ = env.reset(seed=0)
    assert obs["achieved_goal"].shape == (32,) and obs["observation"].shape == (8,)
    obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
    assert np.isfinite(r) and r <= 0 and not term
    assert 0 < info["distance"] < 1 and info["is_success"] in (0.0, 1.0)
    env.close()


def test_latent_reward_is_zero_at_the_goal_pose_and_matches_compute_reward(demos, tmp_path):
    out, _ = demos
    model = build_model(EmbeddingConfig(image_size=32, embedding_dim=8), seed=2)
    save_model(tmp_path / "m.pt", model)
    env = make_env("arm-reach-image", model=str(tmp_path / "m.pt"), goal_image=str(out / "goal.png"))
    goal_q = json.loads((out / "goal.json").read_text())["goal_joints"]
    obs, _ = env.reset(seed=0, options={"start": goal_q})
    # the goal image is a lossless render of this very pose: same frame, same embedding, reward 0
    assert obs["achieved_goal"] == pytest.approx(obs["desired_goal"], abs=1e-6)
    obs, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["distance"] < 0.01 and info["is_success"] == 1.0  # goal.json beside goal.png gives the truth
    assert r == pytest.approx(
        float(env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], None))
    )
    obs, _ = env.reset(seed=1)  # a random start is far from the goal in the image
    obs, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert r < 0 and info["distance"] > 0.04  # (an untrained embedding: tiny but non-zero distances)
    a, d = np.zeros((3, 8)), np.ones((3, 8))
    assert env.unwrapped.compute_reward(a, d, None) == pytest.approx([-8.0, -8.0, -8.0])  # vectorised
    env.close()


def test_distance_reward_is_the_unsquared_latent_distance():
    with pytest.warns(UserWarning, match="untrained"):
        env = make_env("arm-reach-image", reward="distance")
    a, d = np.zeros((2, 32)), np.full((2, 32), 0.5)  # ||a - d|| = 0.5 * sqrt(32), by hand
    assert env.unwrapped.compute_reward(a, d, None) == pytest.approx([-0.5 * 32**0.5] * 2)
    obs, _ = env.reset(seed=0)
    obs, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert r == pytest.approx(-info["latent_distance"])  # info keeps the (unsquared) latent distance
    env.close()
    with pytest.raises(ValueError, match="reward='cubed'"), pytest.warns(UserWarning, match="untrained"):
        make_env("arm-reach-image", reward="cubed")


def test_goal_without_known_position_reports_nan(demos, tmp_path):
    out, _ = demos
    img = read_image(out / "goal.png", 32)
    from teachbot.perception.video import write_image

    write_image(tmp_path / "mine.png", img)  # no goal.json beside it
    save_model(tmp_path / "m.pt", build_model(EmbeddingConfig(image_size=32), seed=0))
    env = make_env("arm-reach-image", model=str(tmp_path / "m.pt"), goal_image=str(tmp_path / "mine.png"))
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert np.isnan(info["distance"]) and np.isnan(info["is_success"]) and np.isfinite(r)
    env.close()


def test_frames_can_come_from_the_bufferless_camera(demos, tmp_path):
    from teachbot.perception.reward import LatentGoal
    from teachbot.robots.camera import VideoFileCamera

    out, _ = demos
    model = build_model(EmbeddingConfig(image_size=32, embedding_dim=8), seed=5)
    save_model(tmp_path / "m.pt", model)
    cam = VideoFileCamera(out / "demo_000.avi", fps=200.0, loop=True)
    env = make_env(
        "arm-reach-image", model=str(tmp_path / "m.pt"), goal_image=str(out / "goal.png"), camera=cam
    )
    frames = read_folder(out, size=32)[0][0]
    ys = LatentGoal(model, None).encode(frames)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(4, np.float32))
        # the state is the embedding of a frame of the camera's video, not of the sim render
        assert np.min(np.abs(ys - obs["achieved_goal"]).max(axis=1)) < 1e-5
    env.close()
    assert not cam.running  # env.close() closes its camera
