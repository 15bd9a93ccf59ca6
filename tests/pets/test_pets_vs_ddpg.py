"""``pets-vs-ddpg`` (issue 18): the ratio statistics, the stop at the criterion, option errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy import stats

from teachbot.experiments.pets_vs_ddpg import PetsVsDdpg, _steps_to, ratio_summary, stop_at_trainer


def test_steps_to_first_hit_or_censored():
    assert _steps_to([100, 200, 300], [5.0, 1.9, 1.0], 800, 2.0) == (200.0, 1.0)
    assert _steps_to([100, 200], [5.0, 2.1], 800, 2.0) == (801.0, 0.0)  # budget + 1, not reached
    assert _steps_to([100], [2.0], 800, 2.0) == (100.0, 1.0)  # <= is a hit


def test_ratio_summary_hand_computed():
    p, d = np.array([100.0, 200.0]), np.array([1000.0, 1000.0])
    s = ratio_summary(p, d)
    assert s["ratio_of_means"] == pytest.approx(1000 / 150)
    assert s["geomean_ratio"] == pytest.approx(np.sqrt(10 * 5))
    # resamples of 2 seeds: ratio of means is 10 (both seed 0, p 1/4), 6.67 (1/2) or 5 (1/4)
    assert s["ratio_of_means_ci"] == pytest.approx([5.0, 10.0])
    assert s["per_seed_ratio"] == pytest.approx([10.0, 5.0])
    assert s["welch_steps"]["note"]  # n = 2: no t-test


def test_ratio_summary_welch_matches_scipy():
    p = np.array([150.0, 300.0, 250.0, 100.0])
    d = np.array([9000.0, 12001.0, 7500.0, 10500.0])
    s = ratio_summary(p, d)
    ref = stats.ttest_ind(d, p, equal_var=False)
    assert s["welch_steps"]["p"] == pytest.approx(ref.pvalue)
    assert s["welch_steps"]["t"] == pytest.approx(ref.statistic)
    ref_log = stats.ttest_ind(np.log10(d), np.log10(p), equal_var=False)
    assert s["welch_log10_steps"]["p"] == pytest.approx(ref_log.pvalue)
    lo, hi = s["ratio_of_means_ci"]
    assert lo < s["ratio_of_means"] < hi
    assert min(d / p) <= lo and hi <= max(d / p)  # a ratio of means lies between the extreme ratios


def test_ratio_summary_bad_input():
    with pytest.raises(ValueError, match="equal-length"):
        ratio_summary(np.array([1.0, 2.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="> 0"):
        ratio_summary(np.array([0.0, 2.0]), np.array([1.0, 1.0]))


def test_options_errors_name_the_value():
    assert PetsVsDdpg().preset == "arm"  # the shipped tuned model is the default
    with pytest.raises(ValueError, match="preset='nope'"):
        PetsVsDdpg(preset="nope")
    with pytest.raises(ValueError, match="stop_at_criterion='yes'"):
        PetsVsDdpg(stop_at_criterion="yes")
    assert PetsVsDdpg(stop_at_criterion="1").stop and not PetsVsDdpg(stop_at_criterion="0").stop  # --set
    assert PetsVsDdpg(stop_at_criterion=True).stop and not PetsVsDdpg().stop
    with pytest.raises(Exception, match="no_such"):
        PetsVsDdpg(no_such=1)


def _ddpg_overrides(steps: int) -> dict:
    return {
        "steps": steps,
        "seed": 0,
        "update_schedule": "episode",
        "gradient_steps": 1,
        "batch_size": 16,
        "learning_starts": 50,
        "eval_every": 100,
        "eval_episodes": 1,
        "checkpoint_every": steps,
        "save_buffer": False,
        "progress": False,
        "agent.hidden": [16, 16],
        "env.goal_mode": "sphere",
        "env.max_episode_steps": 50,
    }


@pytest.mark.parametrize("stop_cm, evals", [(1e6, 1), (-1.0, 3), (None, 3)])
def test_stop_at_trainer_stops_at_the_first_eval_meeting_it(tmp_path, stop_cm, evals):
    out = tmp_path / "run"
    stop_at_trainer(stop_cm, "arm-reach", "ddpg", out, _ddpg_overrides(300)).train()
    with open(out / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == evals
    assert [int(r["step"]) for r in rows] == [100, 200, 300][:evals]
    assert (out / "checkpoints" / "last.pt").is_file()  # stopped cleanly: checkpoint written


def test_quick_run_stops_both_conditions_at_the_first_evaluation(tmp_path):
    """threshold 10 m: every evaluation meets it, so both agents stop at their first one."""
    exp = PetsVsDdpg(stop_at_criterion=1, threshold=10.0)
    res = exp.run_seed(0, tmp_path, quick=True)
    assert res.curves["pets"]["final_error_cm"].x == [150.0]  # warm-up + 2 planned episodes
    assert res.curves["ddpg"]["final_error_cm"].x == [100.0]  # quick: evaluation every 2 episodes
    for c in ("pets", "ddpg"):
        assert res.scalars[c]["reached"] == 1.0 and res.extra[c]["stopped_at_criterion"]
        assert res.scalars[c]["cpu_s"] > 0 and res.scalars[c]["wall_s"] > 0
    exp2 = PetsVsDdpg(stop_at_criterion=0, threshold=10.0)
    res2 = exp2.run_seed(0, tmp_path / "b", quick=True)
    assert len(res2.curves["ddpg"]["final_error_cm"].x) == 3  # 300 quick steps, every 100: no stop
    assert res2.curves["pets"]["final_error_cm"].x[0] == 150.0
    assert not res2.extra["pets"]["stopped_at_criterion"]


def test_report_extra_ratio_line(tmp_path):
    from teachbot.experiments.base import SeedResult

    def seed(p_steps, p_hit, d_steps, d_hit):
        r = SeedResult()
        r.scalars = {
            "pets": {"steps_to_2cm": p_steps, "reached": p_hit, "cpu_s": 10.0},
            "ddpg": {"steps_to_2cm": d_steps, "reached": d_hit, "cpu_s": 100.0},
        }
        r.extra = {"pets": {"budget": 800}, "ddpg": {"budget": 12000}}
        return r

    txt = PetsVsDdpg().report_extra([seed(100, 1.0, 1000, 1.0), seed(200, 1.0, 12001, 0.0)], tmp_path)
    assert "| 1 | 200 | > 12000 | >= 60.0 |" in txt  # censored DDPG: the ratio is a lower bound
    assert "PETS 150 (0 of 2 censored), DDPG+HER 6500 (1 of 2 censored)" in txt
    assert "Ratio of means DDPG+HER / PETS: 43.34" in txt
    assert "CPU: PETS 20 s, DDPG+HER 200 s" in txt
    assert "Welch t: n too small" in txt
