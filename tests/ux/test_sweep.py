"""Issue 20 (5): ``teachbot sweep`` on Ray Tune, checked on a case with known results.

A random agent on point-reach never reaches the goal in 5 or 20 steps (the goal is >= 0.25 away
and a random walk of at most 0.1 per step rarely ends within 0.05 of it), so its sparse return is
exactly -max_episode_steps: the sweep over env.max_episode_steps = 5, 20 must find -5 and -20 and
rank 5 first.
"""

from __future__ import annotations

import json

import pytest

pytest.importorskip("ray.tune", reason="Ray Tune is the optional [ray] extra (scripts/setup.sh installs it)")

from teachbot.sweep import SweepError, parse_space, run_sweep  # noqa: E402


def test_parse_space_grids_samplers_and_errors():
    space, sampled = parse_space(["batch_size=64,256", "agent.actor_lr=loguniform:1e-4:1e-2"], seeds=3)
    assert space["batch_size"] == {"grid_search": [64, 256]} and space["seed"] == {"grid_search": [0, 1, 2]}
    assert sampled and 1e-4 <= space["agent.actor_lr"].sample() <= 1e-2
    for bad in ("nokey", "x=uniform:1", "x=uniform:2:1", "x=loguniform:a:b"):
        with pytest.raises(SweepError, match="--param"):
            parse_space([bad], seeds=1)


@pytest.mark.slow
def test_sweep_finds_the_known_returns(tmp_path):
    base = {"steps": 40, "eval_episodes": 2, "eval_every": 0}
    report = run_sweep(
        "point-reach",
        "random",
        ["env.max_episode_steps=5,20"],
        tmp_path,
        base,
        metric="return_mean",
        workers=2,
    )
    d = json.loads((tmp_path / "sweep.json").read_text())
    got = sorted((t["config"]["env.max_episode_steps"], t["return_mean"]) for t in d["trials"])
    assert got == [(5, -5.0), (20, -20.0)]
    for t in d["trials"]:  # each trial is an ordinary run folder
        cfg = json.loads((tmp_path / "trials" / t["run_dir"].rsplit("/", 1)[1] / "config.json").read_text())
        assert cfg["env_kwargs"]["max_episode_steps"] == t["config"]["env.max_episode_steps"]
    text = report.read_text()
    assert text.index("| 1 | 5 |") < text.index("| 2 | 20 |")
    assert (tmp_path / "plots" / "sweep_env_max_episode_steps.png").is_file()
