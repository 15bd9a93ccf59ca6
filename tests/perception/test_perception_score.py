"""The perception scores of issue 12: ``poses`` (reward vs true distance over random arm poses) and ``videos``."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.perception.poses import NEAR, PoseSet, render_poses
from teachbot.perception.score import evaluate_model, pair_order_fraction, score_embeddings


@pytest.fixture(scope="module")
def poses() -> PoseSet:
    return render_poses(30, size=32, seed=5, progress=False)


def test_pose_set_groups_and_true_tool(poses):
    from teachbot.robots.arm.kinematics import fk

    assert poses.frames.shape == (30, 32, 32, 3) and poses.goal_frame.shape == (32, 32, 3)
    assert sorted(set(poses.group.tolist())) == ["front", "joints", "near"]
    np.testing.assert_allclose(poses.tool, fk(poses.joints), atol=1e-6)  # the rendered arm is at fk(q)
    d = np.linalg.norm(poses.tool - poses.goal_xyz, axis=-1)
    assert (d[poses.group == "near"] <= NEAR + 1e-6).all()
    assert np.abs(poses.frames[0].astype(int) - poses.frames[1]).mean() > 0.5  # poses look different


def test_true_tool_position_scores_one(poses):
    s = score_embeddings(poses.tool, poses.goal_xyz, poses.tool, poses.goal_xyz, poses.group)
    assert s["spearman"] == pytest.approx(1.0) and s["near_pairs_correct"] == 1.0
    assert s["spearman_near"] == pytest.approx(1.0) and s["message"] == ""


def test_constant_embedding_is_undefined_with_a_message(poses):
    y = np.ones((len(poses.tool), 8))
    s = score_embeddings(y, np.zeros(8), poses.tool, poses.goal_xyz, poses.group)
    assert np.isnan(s["spearman"]) and s["near_pairs_correct"] == 0.0
    assert "constant" in s["message"]


def test_reversed_embedding_scores_minus_one(poses):
    # an embedding whose distance to the goal grows as the true distance shrinks: rho = -1
    d = np.linalg.norm(poses.tool - poses.goal_xyz, axis=-1)
    s = score_embeddings((1.0 / (d + 0.01))[:, None], np.zeros(1), poses.tool, poses.goal_xyz)
    assert s["spearman"] == pytest.approx(-1.0) and s["near_pairs_correct"] == 0.0


def test_pair_order_fraction_hand_computed():
    true_d = np.array([0.01, 0.02, 0.03])
    # pairs (0,1) (0,2) (1,2): latent orders (0,1) right, (0,2) right, (1,2) wrong -> 2/3
    assert pair_order_fraction(np.array([1.0, 3.0, 2.0]), true_d) == pytest.approx(2 / 3)
    assert np.isnan(pair_order_fraction(np.array([1.0]), np.array([0.01])))


def test_evaluate_model_trained_and_untrained_side_by_side(tmp_path, poses):
    from teachbot.perception.model import EmbeddingConfig, build_model, save_model

    m = save_model(tmp_path / "m.pt", build_model(EmbeddingConfig(image_size=32), seed=1))
    poses.save(tmp_path / "poses.npz")
    res = evaluate_model(m, n_poses=30, cache=tmp_path / "poses.npz", progress=False)
    assert set(res["poses"]) == {"trained", "untrained"}
    for k in ("trained", "untrained"):
        assert -1.0 <= res["poses"][k]["spearman"] <= 1.0 and res["poses"][k]["n"] == 30
