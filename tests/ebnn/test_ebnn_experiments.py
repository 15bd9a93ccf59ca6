"""The EBNN experiments' protocol pieces: the frozen obstacle test, the LOB*-matched transfer condition."""

from __future__ import annotations

import json

import pytest

from teachbot.experiments.ebnn import CALIBRATED_OBSTACLES, EBNNObstacles, EBNNTransfer


def test_obstacle_experiment_trains_20_episodes_and_tests_the_frozen_world():
    # the calibration (benchmarks/calib_ebnn_obstacles.py, stage 2) froze one occluding 1.4-1.8 m box
    assert CALIBRATED_OBSTACLES == {
        "room": "A",
        "marker": "fixed",
        "obstacles": 1,
        "obstacle_size": (1.4, 1.8),
        "occlusion": True,
    }
    assert EBNNObstacles.default_episodes == 20
    assert EBNNObstacles.tests["test_success_calibrated"] is CALIBRATED_OBSTACLES


@pytest.mark.slow  # one quick seed of ebnn-transfer: ~10 s
def test_matched_own_models_get_the_transferred_models_mean_slope_weight(tmp_path):
    exp = EBNNTransfer()
    res = exp.run_seed(5, tmp_path, quick=True)
    sc = res.scalars
    gain = 0.3  # EBNNConfig's slope_gain
    a_tr, a_own = sc["ebnn"]["lob_alpha_mean"], sc["ebnn-own"]["lob_alpha_mean"]
    assert 0 < a_tr <= 1 and 0 < a_own <= 1
    assert sc["ebnn"]["slope_weight"] == pytest.approx(gain * a_tr)
    matched = sc["ebnn-own-matched"]
    # its slope gain (slope_weight / its own mean α) is 0.3 x the two models' weight ratio
    assert matched["slope_weight"] / matched["lob_alpha_mean"] == pytest.approx(gain * a_tr / a_own)
    assert "lob_alpha_mean" not in sc["qlambda"]  # plain Q fits no slopes
    json.dumps(res.scalars)  # the result is plain JSON


def test_matched_condition_refuses_a_zero_slope_term(tmp_path):
    with pytest.raises(ValueError, match="agent.slope_gain=0.0"):
        EBNNTransfer(**{"agent.slope_gain": "0"}).run_seed(5, tmp_path, quick=True)


@pytest.mark.slow  # one quick seed of ebnn-obstacles: ~5 s
def test_model_obstacles_ablation_trains_models_on_the_calibrated_boxes(tmp_path):
    res = EBNNObstacles(model_obstacles="true").run_seed(5, tmp_path, quick=True)
    trained_on = res.extra["models"]["trained_on"]
    assert trained_on["obstacles"] == {"obstacles": 1, "obstacle_size": [1.4, 1.8], "occlusion": True}
    assert (tmp_path / "store" / "roomA-seed5-n600-direct-obstacles.pt").is_file()
    default = EBNNObstacles().run_seed(5, tmp_path / "default", quick=True)
    assert default.extra["models"]["trained_on"]["obstacles"] == {}  # the paper's: no obstacles
