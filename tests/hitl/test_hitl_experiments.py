"""Experiments A-G wire up: run_seed results, the Table 2/3 layout, the plots."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teachbot.config import ConfigError
from teachbot.experiments.hitl import moving_average
from teachbot.registry import entries, get


def test_moving_average_window_10():
    x = np.arange(1, 13, dtype=float)
    np.testing.assert_allclose(moving_average(x), [1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5, 5.5, 6.5, 7.5])


def test_all_seven_registered_with_their_conditions():
    names = [f"hitl-{x}" for x in "abcdefg"]
    assert set(names) <= set(entries("experiment"))
    e = get("experiment", "hitl-e").factory()
    assert len(e.conditions) == 8 and e.n_steps == 70
    assert ("front/pretrain", "front/scratch") in e.comparisons
    assert get("experiment", "hitl-g").factory().agent_cfg.output_k == 0.5
    with pytest.raises(ConfigError):
        get("experiment", "hitl-c").factory(stepz="3")


def test_runner_report_has_both_tests_and_plots(tmp_path):
    from teachbot.experiments.runner import run_experiment

    report = run_experiment(
        "hitl-d", seeds=2, workers=1, out=tmp_path, quick=True, options={"steps": "15"}, progress=False
    )
    text = report.read_text()
    assert "Per step, one robot" in text and "Per seed" in text and "disagree" in text
    for png in (
        "hitl_trajectories.png",
        "hitl_one_robot.png",
        "hitl_pretrain_loss.png",
        "curve_min_sensor_avg10.png",
    ):
        assert (tmp_path / "plots" / png).stat().st_size > 1000
    res = json.loads((tmp_path / "seeds" / "0" / "result.json").read_text())
    run = res["extra"]["runs"]["dynamic/pretrain"]
    assert len(run["mins"]) == 15 and len(run["losses"]) == 15 and len(run["obstacle"]) == 15
    assert res["scalars"]["dynamic/pretrain"]["mean_min_sensor"] == pytest.approx(np.mean(run["mins"]))


def test_experiment_g_outputs_plot(tmp_path):
    from teachbot.experiments.runner import run_experiment

    run_experiment(
        "hitl-g", seeds=2, workers=1, out=tmp_path, quick=True, options={"steps": "10"}, progress=False
    )
    assert (tmp_path / "plots" / "hitl_outputs.png").is_file()
