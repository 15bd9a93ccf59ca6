"""Fig. 3 experiments: paired starts, per-epoch counts, and a small learning run with a threshold."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.agents.idk_dqn.agent import IdkDQNConfig
from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts
from teachbot.experiments.idk import SCHEDULES, IdkGrid10, IdkUndecidable, run_condition
from teachbot.registry import entries


def test_experiments_are_registered():
    assert {"idk-grid10", "idk-grid20", "idk-undecidable"} <= set(entries("experiment"))


def test_quick_seed_pairs_conditions_on_the_same_starts(tmp_path):
    exp = IdkUndecidable(epochs="8", conditions="idk,egreedy-1.0")
    res = exp.run_seed(3, tmp_path, quick=True)
    assert set(res.scalars) == {"idk", "egreedy-1.0"} and exp.comparisons == (("idk", "egreedy-1.0"),)
    assert res.extra["starts"] == [list(s) for s in edge_starts(10, 8, 3)]
    for cond in res.scalars:
        steps = np.array(res.curves[cond]["steps"].y)
        assert len(steps) == 8 and np.all((steps >= 1) & (steps <= 100))
        assert res.scalars[cond]["steps_mean"] == pytest.approx(steps.mean())
        # the paper's success rate: the fraction of *all* epochs of the run that reached the goal
        succ = np.array(res.curves[cond]["success"].y)
        assert res.scalars[cond]["success_rate"] == pytest.approx(succ.mean())
        assert res.scalars[cond]["success_last20"] == pytest.approx(succ[-20:].mean())
        assert np.all(succ[steps < 100] == 1)  # an attempt that stopped before the limit reached the goal
    assert res.scalars["idk"]["eps_random_per_epoch"] == 0.0
    assert res.scalars["egreedy-1.0"]["idk_per_epoch"] == 0.0
    # epsilon = 1 for the first 10 epochs: every step of the control is epsilon-random
    rnd = np.array(res.curves["egreedy-1.0"]["random_actions"].y)
    np.testing.assert_array_equal(rnd, res.curves["egreedy-1.0"]["steps"].y)
    with pytest.raises(ValueError):
        IdkUndecidable(bogus="1")
    with pytest.raises(ValueError):
        IdkUndecidable(conditions="idk,nope")


def test_conditions_and_comparisons_exist():
    from teachbot.experiments.idk import COMPARISONS, IdkGrid10, IdkGrid20

    for cls in (IdkGrid10, IdkGrid20, IdkUndecidable):
        exp = cls()
        assert set(exp.conditions) <= set(SCHEDULES) and exp.comparisons
        assert ("idk", "egreedy-1.0") in exp.comparisons  # the pre-registered primary test
    assert all(a in SCHEDULES and b in SCHEDULES for a, b in COMPARISONS)
    assert SCHEDULES["idk"] == {"mode": "idk", "idk_margin": 0.0}  # the paper's rule, pinned


def test_idk_agent_learns_grid10():
    """100 epochs of online learning on the 10x10 grid (~2k steps). A uniformly random policy succeeds
    in 14 % of attempts here (measured, 2,000 episodes) and needs ~80 steps; the learner must succeed in
    >= 80 % of the last 30 attempts with a mean of <= 3x the optimal number of steps."""
    starts = edge_starts(10, 100, seed=11)
    r, _ = run_condition(10, False, starts, IdkDQNConfig(), seed=11)
    env = GraspGridEnv(10)
    optimal = []
    for s in starts[-30:]:
        env.reset(options={"start": s})
        optimal.append(env.optimal_steps())
    assert r["success"][-30:].mean() >= 0.8, r["success"][-30:]
    assert r["steps"][-30:].mean() <= 3 * np.mean(optimal), (r["steps"][-30:].mean(), np.mean(optimal))
    assert r["idk"][:10].sum() > 0, "an untrained network should say 'I don't know' somewhere"


def test_schedules_are_the_papers():
    assert SCHEDULES["egreedy-1.0"] == {"mode": "egreedy", "eps_start": 1.0, "eps_decay": 0.05}
    assert SCHEDULES["egreedy-0.5"] == {"mode": "egreedy", "eps_start": 0.5, "eps_decay": 0.01}
    c = IdkDQNConfig()
    assert c.eps_every == 10 and c.lr == 0.3 and c.batch_size == 30 and c.replay_size == 1000
    assert c.hidden == 40
    assert c.idk_margin == 0.5, "the agent's default is the idk-margin condition's rule"
    # the paper's strict argmax is one setting away, and every paper-rule condition pins it
    assert SCHEDULES["idk-margin"] == {"mode": "idk", "idk_margin": 0.5}
    for cond in ("idk", "idk-noclip", "idk-store", "idk-bias1"):
        assert SCHEDULES[cond]["idk_margin"] == 0.0, cond


def test_diagnostics_count_idk_states_and_no_ops():
    """Revelation 1 never trains the IDK output as IDK, and a bias of 100 puts it far above every
    return the other outputs can learn ([-20, 1]): IDK must be the strict argmax in every sim image
    and chosen at every step. A no-op (a move into a stop or a failed grasp) is one of the steps."""
    starts = edge_starts(10, 3, seed=5)
    cfg = IdkDQNConfig(revelation=1.0, idk_bias=100.0)
    r, _ = run_condition(10, True, starts, cfg, seed=5)
    np.testing.assert_array_equal(r["idk_states"], 1.0)
    np.testing.assert_array_equal(r["idk"], r["steps"])
    assert np.all((r["noop_steps"] >= 0) & (r["noop_steps"] <= r["steps"]))
    # the undecidable grid has 10 x 10 cells x 2 zooms + black = 201 distinct images; a random walk
    # from an edge for 100 steps pushes into a stop (or grasps off-centre) in some of its steps
    assert r["noop_steps"].sum() > 0


def test_each_seed_exports_the_default_rules_network():
    """seeds/<seed>/idk_policy.npz holds the idk-margin network (the agent's default rule) when that
    condition runs, else the paper's rule's; none with neither."""
    assert IdkGrid10().exported_condition == "idk-margin"
    assert IdkGrid10(conditions="idk,egreedy-1.0").exported_condition == "idk"
    assert IdkGrid10(conditions="egreedy-1.0").exported_condition is None


def test_a_quick_run_writes_the_exported_policy(tmp_path):
    """--quick still writes seeds/<seed>/idk_policy.npz, and the numpy-only policy loads and acts."""
    from teachbot.embedded.qpolicy import QPolicy

    IdkGrid10(conditions="idk-margin").run_seed(3, tmp_path, quick=True)
    policy = QPolicy.load(str(tmp_path / "idk_policy.npz"))
    assert policy.grid == 10
    assert 0 <= policy.greedy(np.zeros((10, 10), np.float32)) < 8
