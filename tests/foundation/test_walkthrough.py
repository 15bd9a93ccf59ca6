"""docs/reference/extending.md's "Add a robot", "Add an agent" and "Add a task" walk-throughs, run as written.

The test executes the Python code blocks of those sections in order (nothing is copied here): a
toy robot and a toy agent are registered from this test module's namespace, then trained,
evaluated and deployed by the stock ``teachbot`` commands, with no edit anywhere else; then a toy
task on the toy robot is registered as an env and driven to its goal.
"""

from __future__ import annotations

import json
import re
import sys
import types
from pathlib import Path

import numpy as np

DOC = Path(__file__).resolve().parents[2] / "docs" / "reference" / "extending.md"


def walkthrough_blocks() -> list[str]:
    text = DOC.read_text()
    start, end = text.index("## Add a robot"), text.index("## Add an experiment")
    return re.findall(r"```python\n(.*?)```", text[start:end], flags=re.S)


def test_the_docs_walkthrough_trains_evaluates_and_deploys_a_toy_robot_and_agent(tmp_path, monkeypatch):
    blocks = walkthrough_blocks()
    assert len(blocks) == 4  # the robot, the agent, the commands, the task
    monkeypatch.chdir(tmp_path)
    module = types.ModuleType("teachbot_walkthrough")  # the user's plugin module
    monkeypatch.setitem(sys.modules, module.__name__, module)
    ns = module.__dict__
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)  # noqa: S102 - our own documentation

    cfg = json.loads((tmp_path / "runs/toy/config.json").read_text())
    assert cfg["agent"] == "toy-gain" and cfg["env_kwargs"]["robot"] == "toy-xy"
    res = json.loads(next((tmp_path / "runs/toy").glob("eval_point-reach_*.json")).read_text())
    dep = json.loads((tmp_path / "runs/toy-deploy/robot/deploy.json").read_text())
    # The toy robot moves exactly to each target, so with the learned gain (~0.2 = the task's
    # action_scale, a little less from clipping at the workspace edge) the controller converges on
    # every goal within the 20 steps (the farthest goal is ~13 steps of 0.2 away): 0.9 leaves room
    # for one goal at the edge. An unlearned toy-gain acts at random (checked below, < 0.5).
    assert res["success_rate"] >= 0.9, res
    assert dep["n"] == 5 and dep["success_rate"] >= 0.9, dep
    assert all(e["status"] == "ok" and e["steps"] == 20 for e in dep["episodes"])

    from teachbot.registry import entries, make_env
    from teachbot.rollout import rollout

    assert "toy-centre" in entries("env")  # the task block registered an env (its own assert ran)
    centre = make_env("toy-centre", robot="toy-xy")
    assert type(centre.unwrapped.robot).__name__ == "ToyXY"

    env = make_env("point-reach", robot="toy-xy")
    assert type(env.unwrapped.robot).__name__ == "ToyXY"
    agent = ns["ToyGain"](env.observation_space, env.action_space, ns["ToyGainConfig"](), seed=0)
    untrained = rollout(env, agent, n_episodes=20, seed=3, stream=1).summary()["success_rate"]
    assert untrained < 0.5, untrained
    learned = json.loads((tmp_path / "runs/toy/config.json").read_text())["agent_config"]
    assert learned == {"lr": 0.5}
    assert np.isfinite(res["return_mean"])
