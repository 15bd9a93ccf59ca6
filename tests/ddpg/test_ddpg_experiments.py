"""her-reach / sim2real experiment plumbing: options, the reach_all helper, Table 4.2 report layout."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.experiments.base import SeedResult
from teachbot.experiments.her_reach import HerReach
from teachbot.experiments.sim2real import CONDITIONS, Sim2Real, reach_all
from teachbot.registry import make_env


def test_unknown_options_fail_clearly():
    with pytest.raises(ValueError, match="unknown experiment option.*epoch"):
        HerReach(epoch="3")
    with pytest.raises(ValueError, match="at least 3"):
        Sim2Real(goals="2")
    assert HerReach(epochs="5").epochs == 5  # --set values arrive as strings


def test_reach_with_ik_policy_lands_on_goal():
    """The analytic-IK baseline reaches an Eq. 4.1 goal on the sim arm to well under the 4 cm
    success radius (the arm helper measured ~0.2 cm); a wrong goal hand-off in reach_all() (goal i to
    episode i, through the rollout loop's per-episode options) would not."""
    from teachbot.robots.arm.ik_policy import IKPolicy

    env = make_env("arm-reach")
    goals = np.array([[0.15, 0.08, 0.16], [0.1, -0.12, 0.2]])
    achieved = reach_all(env, IKPolicy(), goals, seed=1)
    assert achieved.shape == (2, 3) and np.all(np.linalg.norm(achieved - goals, axis=1) < 0.01)
    env.close()


def test_table_4_2_layout():
    goals = [[0.1, 0.0, 0.2], [0.0, 0.1, 0.2], [0.2, 0.0, 0.1]]
    table = {"goals": goals}
    for c in CONDITIONS:
        for where in ("sim", "real"):
            off = 0.01 if c != "ik" else 0.001
            table[f"{c}/{where}/achieved"] = (np.array(goals) - off).tolist()
    r = SeedResult(extra={"table": table, "train_steps": 100, "gradient_steps_per_episode": 5})
    md = Sim2Real().report_extra([r], None)  # type: ignore[arg-type]
    assert "| 0.1000 0.0000 0.2000 | 0.0900 -0.0100 0.1900 | 0.0100 0.0100 0.0100 |" in md
    assert "| ik | real | 0.10 | 0.10 | 0.10 | 0.17 |" in md  # 0.1 cm per axis, sqrt(3) * 0.1 cm


def test_sim2real_trains_with_its_threshold_and_reports_convergence(tmp_path, monkeypatch):
    """``train_threshold`` reaches both trainings (plain and dynrand) as the env's sparse-reward
    radius, a bad one is named, and each seed records its training-time evaluation distances."""
    import teachbot.experiments.sim2real as s2r

    with pytest.raises(ValueError, match="train_threshold=0.0"):
        Sim2Real(train_threshold="0")
    seen: list[dict] = []

    from teachbot.robots.arm.ik_policy import IKPolicy

    class _T:
        agent = IKPolicy()  # stands in for the trained agent: reach_all only needs act()/reset()

    def fake_train(out, seed, mode, epochs, episodes, nb, T, n_eval, extra=None):
        seen.append(dict(extra or {}))
        out.mkdir(parents=True)
        rows = "step,success_rate,return_mean,final_distance_mean\n" + "".join(
            f"{100 * (i + 1)},0.5,-10,{0.1 / (i + 1)}\n" for i in range(8)
        )
        (out / "eval.csv").write_text(rows)
        return _T()

    monkeypatch.setattr(s2r, "train_arm", fake_train)
    res = Sim2Real(train_threshold="0.015", goals="3").run_seed(0, tmp_path, quick=True)
    assert [e["env.distance_threshold"] for e in seen] == [0.015, 0.015]
    assert "env.dynamics_randomization" not in seen[0] and seen[1]["env.dynamics_randomization"] is True
    fe = res.extra["training_evaluations"]["plain"]
    assert fe["final_sim_eval_distance_cm"] == pytest.approx(100 * 0.1 / 8)
    assert fe["last_quarter_sim_eval_distance_cm"] == pytest.approx(100 * np.mean([0.1 / 7, 0.1 / 8]))
    assert 0.0 <= res.scalars["ik"]["real_success_2cm"] <= 1.0


def test_sim2real_learned_option_trains_only_the_named_policies(tmp_path, monkeypatch):
    """``learned=plain`` trains one policy (no dynamics randomization), reports plain and IK only,
    tests only plain vs IK, and lays Table 4.2 out without a dynrand column; a bad name is refused."""
    import teachbot.experiments.sim2real as s2r
    from teachbot.robots.arm.ik_policy import IKPolicy

    for bad in ("plane", "", "plain,plain", "ik"):
        with pytest.raises(ValueError, match="learned="):
            Sim2Real(learned=bad)
    assert Sim2Real().conditions == CONDITIONS  # the default is unchanged
    seen: list[dict] = []

    class _T:
        agent = IKPolicy()

    def fake_train(out, seed, mode, epochs, episodes, nb, T, n_eval, extra=None):
        seen.append(dict(extra or {}))
        out.mkdir(parents=True)
        (out / "eval.csv").write_text("step,success_rate,return_mean,final_distance_mean\n100,0.5,-10,0.05\n")
        return _T()

    monkeypatch.setattr(s2r, "train_arm", fake_train)
    exp = Sim2Real(learned="plain", goals="3")
    assert exp.conditions == ("plain", "ik") and exp.comparisons == (("plain", "ik"),)
    res = exp.run_seed(0, tmp_path, quick=True)
    assert len(seen) == 1 and "env.dynamics_randomization" not in seen[0]
    assert set(res.scalars) == {"plain", "ik"} and not (tmp_path / "dynrand").exists()
    md = exp.report_extra([res], tmp_path)
    assert "learned + DR" not in md and "| plain | real |" in md and "| ik | sim |" in md
    assert "| learned (plain) achieved | learned (plain) error | IK achieved | IK error |" in md
    assert "## Table 4.2 layout (seed 0, first three goals" in md  # the seed it shows is named


def test_her_reach_quick_keeps_the_options_the_user_set(tmp_path, monkeypatch):
    """``--quick`` shrinks only what ``--set`` did not name: epochs=2 stays 2 under --quick, the
    unset episodes / n_batches / eval_episodes take the quick budget, and without --quick the
    full defaults apply."""
    import teachbot.experiments.her_reach as hr

    calls: list[tuple] = []

    def fake_train(out, seed, mode, epochs, episodes, nb, T, n_eval, env="arm-reach", extra=None):
        calls.append((mode, epochs, episodes, nb, n_eval))
        out.mkdir(parents=True)
        rows = "step,success_rate,return_mean,final_distance_mean\n" + "".join(
            f"{i},1.0,-5,0.01\n" for i in range(epochs)
        )
        (out / "eval.csv").write_text(rows)

    monkeypatch.setattr(hr, "train_arm", fake_train)
    HerReach(epochs="2").run_seed(0, tmp_path / "a", quick=True)
    assert calls == [("fixed", 2, 4, 10, 4), ("front", 2, 4, 10, 5), ("sphere", 2, 8, 10, 5)]
    calls.clear()
    HerReach().run_seed(0, tmp_path / "b", quick=False)
    assert calls == [("fixed", 20, 10, 25, 4), ("front", 20, 10, 25, 20), ("sphere", 20, 20, 25, 20)]
