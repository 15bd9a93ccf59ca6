"""A small, fast training run gives a monotone reward on synthetic videos of a moving square;
training is deterministic under a seed; the CLI writes a complete run directory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teachbot.cli import main
from teachbot.perception.model import EmbeddingConfig, build_model, load_model
from teachbot.perception.tcn import TCNConfig, spearman_to_time, train_tcn, video_rewards
from teachbot.perception.video import moving_square_video, write_video


def _squares(seeds, noise=20.0):
    return [moving_square_video(30, 32, 6, seed=s, noise=noise) for s in seeds]


def test_trained_model_gives_monotone_reward_on_a_moving_square():
    train, held = _squares(range(6)), _squares(range(100, 106))
    model = build_model(EmbeddingConfig(image_size=32, embedding_dim=16), seed=1)
    before = spearman_to_time(model, held)
    hist = train_tcn(model, train, TCNConfig(steps=150, batch_size=32, seed=1, margin_every=30))
    after = spearman_to_time(model, held)
    # measured (CPU): untrained mean 0.56 (min 0.09) for this init; trained 0.993 (min 0.968). Thresholds leave
    # room for platform float differences, and are far above what the untrained model reaches.
    assert np.mean(before) < 0.8
    assert np.mean(after) >= 0.95 and np.min(after) >= 0.9
    assert np.mean(hist["loss"][-20:]) < 0.25 * 0.2  # far below the hinge's plateau alpha = 0.2 (no collapse)
    r = video_rewards(model, held[0])
    assert r[-1] == pytest.approx(0.0, abs=1e-6) and r.argmax() == len(r) - 1  # reward peaks at the goal
    assert np.mean(np.diff(r) > 0) > 0.7  # mostly increasing step by step


def test_training_is_deterministic_under_a_seed():
    vids = _squares(range(3))
    cfg = TCNConfig(steps=6, batch_size=8, seed=4)
    h = [train_tcn(build_model(EmbeddingConfig(image_size=32), seed=4), vids, cfg)["loss"] for _ in range(2)]
    assert h[0] == h[1]


def test_train_rejects_frames_of_the_wrong_size():
    with pytest.raises(ValueError, match="expects"):
        train_tcn(build_model(EmbeddingConfig(image_size=48)), _squares([0]), TCNConfig(steps=1))


def test_cli_train_writes_model_report_and_metrics(tmp_path):
    for s in range(4):
        write_video(tmp_path / "videos" / f"demo{s}.avi", moving_square_video(20, 32, 6, seed=s))
    out = tmp_path / "run" / "model.pt"
    rc = main(
        [
            "perception",
            "train",
            "--videos",
            str(tmp_path / "videos"),
            "--out",
            str(out),
            "--holdout",
            "1",
            "--no-progress",
            "--set",
            "steps=5",
            "--set",
            "image_size=32",
            "--set",
            "batch_size=4",
        ]
    )
    assert rc == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["eval_videos"] == ["demo3.avi"] and len(m["train_videos"]) == 3
    assert -1 <= m["spearman_after_mean"] <= 1 and m["train_seconds"] > 0
    for f in ("report.md", "goal.png", "plots/before.png", "plots/after.png", "plots/loss.png"):
        assert (tmp_path / "run" / f).is_file(), f
    assert load_model(out).cfg.image_size == 32
    assert main(["perception", "score", "--model", str(out), "--videos", str(tmp_path / "videos")]) == 0
