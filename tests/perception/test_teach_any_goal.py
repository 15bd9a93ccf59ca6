"""Teaching a goal the user names: goal parsing, the camera's view, perception reuse, and a learner
that never sees the true goal position."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from teachbot.cli import main
from teachbot.perception.demos import CAMERA, goal_in_view, make_demos, parse_goal, project


def test_projection_of_hand_computed_points():
    v = {"lookat": (0.0, 0.0, 0.0), "distance": 1.0, "azimuth": 0.0, "elevation": 0.0}
    # the camera sits at (-1, 0, 0) looking along +x: lookat is the image centre
    assert project(np.zeros(3), v) == pytest.approx([0.0, 0.0])
    f = 1.0 / math.tan(math.radians(45.0) / 2)
    # +y is the camera's left (right = forward x up = (0, -1, 0)); +z is up, i.e. image y < 0
    assert project(np.array([0.0, 0.1, 0.0]), v) == pytest.approx([-0.1 * f, 0.0])
    assert project(np.array([1.0, 0.0, 0.2]), v) == pytest.approx([0.0, -0.1 * f])  # twice as deep
    assert np.isnan(project(np.array([-2.0, 0.0, 0.0]), v)).all()  # behind the camera


def test_goal_parsing_names_the_bad_goal():
    assert parse_goal(None) == pytest.approx([0.17, 0.0, 0.17])
    assert parse_goal("0.12,-0.1,0.15") == pytest.approx([0.12, -0.1, 0.15])
    with pytest.raises(ValueError, match=r"1\.0, 1\.0, 1\.0.*outside"):
        parse_goal("1,1,1")
    with pytest.raises(ValueError, match="expected 3 coordinates"):
        parse_goal("0.1,0.2")
    with pytest.raises(ValueError, match="expected X,Y,Z"):
        parse_goal("0.1,y,0.2")
    a, b = parse_goal("random", seed=4), parse_goal("random", seed=4)
    assert a == pytest.approx(b) and goal_in_view(a)  # seeded, and the camera sees it
    assert not np.allclose(a, parse_goal("random", seed=5))


def test_a_goal_outside_the_image_is_refused(monkeypatch):
    import teachbot.perception.demos as demos

    # a camera looking far to the side of the arm sees none of the workspace
    monkeypatch.setattr(demos, "CAMERA", {**CAMERA, "lookat": (0.0, 2.0, 0.1), "distance": 0.3})
    with pytest.raises(ValueError, match="outside the perception camera's image"):
        parse_goal("0.12,-0.1,0.15")


def test_make_demos_cli_goals(tmp_path, capsys):
    out = tmp_path / "demos"
    rc = main(["perception", "make-demos", "--out", str(out), "--n", "3", "--frames", "80", "--size", "32",
               "--goal", "0.12,-0.1,0.15", "--goal", "random", "--seed", "2", "--no-progress"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    info = json.loads((out / "demos.json").read_text())
    assert info["video_goal"] == [0, 1, 0]
    assert info["goals_xyz"][0] == pytest.approx([0.12, -0.1, 0.15])
    assert info["goals_xyz"][1] == pytest.approx(parse_goal("random", seed=2).tolist())
    for k in (0, 1):
        g = json.loads((out / f"goal_{k:03d}.json").read_text())["goal_xyz"]
        assert g == pytest.approx(info["goals_xyz"][k]) and (out / f"goal_{k:03d}.png").is_file()
    assert json.loads((out / "goal.json").read_text())["goal_xyz"] == pytest.approx(info["goals_xyz"][0])
    # each demo ends at its own goal (the servos lag the profile a little: within 1.5 cm)
    assert max(info["final_error_m"]) < 0.015
    rc = main(
        ["perception", "make-demos", "--out", str(tmp_path / "bad"), "--n", "1", "--goal", "0.5,0.5,0.5"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "--goal 0.5,0.5,0.5" in err and "outside" in err
    assert not (tmp_path / "bad").exists()  # nothing written for a refused goal


TINY = ["--steps", "40", "--eval-episodes", "1", "--holdout", "1", "--set", "steps=2",
        "--learner-set", "eval_every=40", "--learner-set", "agent.population=8", "--learner-set", "agent.elites=2",
        "--learner-set", "agent.horizon=3", "--learner-set", "agent.max_train_steps=5", "--learner-set", "learning_starts=20",
        "--learner", "pets-head", "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    d = tmp_path_factory.mktemp("any") / "demos"
    make_demos(d, n=2, frames=36, size=64, seed=0, goal=parse_goal("0.12,-0.1,0.15"), progress=False)
    return d


@pytest.mark.slow
def test_the_learner_never_reads_the_true_goal(demos, tmp_path, capsys):
    """The same seed with and without goal.json beside the goal image (and without demos.json):
    the learner's every training return and evaluation latent return are identical, so nothing the
    learner or the policy choice does depends on the true position; only the report's true error."""
    blind = tmp_path / "blind"
    shutil.copytree(demos, blind)
    (blind / "goal.json").unlink()
    (blind / "demos.json").unlink()
    runs = {}
    for name, d in (("known", demos), ("blind", blind)):
        rc = main(
            ["teach", "--videos", str(d), "--goal", str(d / "goal.png"), "--out", str(tmp_path / name), *TINY]
        )
        assert rc == 0, capsys.readouterr().err
        runs[name] = json.loads((tmp_path / name / "report.json").read_text())
    assert (
        runs["known"]["goal_xyz"] == pytest.approx([0.12, -0.1, 0.15]) and runs["blind"]["goal_xyz"] is None
    )
    assert runs["known"]["eval_latent_return"] == runs["blind"]["eval_latent_return"]
    # the base-facing planner term is on by default; its azimuth is the goal estimate's, not goal.json's
    cfg = json.loads((tmp_path / "blind" / "pets-head" / "config.json").read_text())
    assert float(cfg["agent_overrides"]["yaw_cost"]) == 1.0
    eps = [(tmp_path / n / "pets-head" / "episodes.csv").read_text().splitlines() for n in runs]
    ret = [[line.split(",")[:4] for line in e] for e in eps]
    assert ret[0] == ret[1] and len(ret[0]) > 1
    assert np.isfinite(runs["known"]["final_distance_m"]) and np.isnan(runs["blind"]["final_distance_m"])
    report = (tmp_path / "known" / "report.md").read_text().splitlines()
    assert report[2].startswith("- **Goal**") and "0.120, -0.100, 0.150" in report[2]
    assert report[3].startswith("- **Success**") and report[4].startswith("- **Final distance**")


@pytest.mark.slow
def test_perception_trained_once_teaches_a_new_goal(demos, tmp_path, capsys):
    first = tmp_path / "first"
    assert (
        main(["teach", "--videos", str(demos), "--goal", str(demos / "goal.png"), "--out", str(first), *TINY])
        == 0
    )
    other = tmp_path / "other"
    make_demos(other, n=1, frames=5, size=64, seed=1, goal=parse_goal("0.1,0.1,0.2"), progress=False)
    second = tmp_path / "second"
    rc = main(
        ["teach", "--perception", str(first), "--goal", str(other / "goal.png"), "--out", str(second), *TINY]
    )
    assert rc == 0, capsys.readouterr().err
    s = json.loads((second / "report.json").read_text())
    assert s["perception"]["reused"] and s["perception"]["model"] == str(first / "perception" / "model.pt")
    assert not (second / "perception").exists()  # no perception training in the second run
    assert s["goal_xyz"] == pytest.approx([0.1, 0.1, 0.2])
    rc = main(
        [
            "teach",
            "--perception",
            str(tmp_path / "nowhere"),
            "--goal",
            str(other / "goal.png"),
            "--out",
            str(tmp_path / "x"),
            *TINY,
        ]
    )
    assert rc == 2 and "no model file there" in capsys.readouterr().err


def test_score_reports_spearman_within_8cm():
    from teachbot.perception.score import score_embeddings

    rng = np.random.default_rng(0)
    goal = np.array([0.12, -0.1, 0.15])
    tool = goal + rng.normal(scale=0.06, size=(300, 3))
    d = np.linalg.norm(tool - goal, axis=1)
    perfect = score_embeddings(tool, goal, tool, goal)  # the tool position itself: a perfect reward
    assert perfect["spearman"] == pytest.approx(1.0) and perfect["spearman_within_8cm"] == pytest.approx(1.0)
    assert perfect["within_8cm_n"] == int((d <= 0.08).sum())
    # a reward that knows only far from near: perfect overall ranking is lost inside 8 cm
    coarse = score_embeddings(np.where(d[:, None] <= 0.08, 0.0, tool), goal, tool, goal)
    assert np.isnan(coarse["spearman_within_8cm"])  # constant inside: undefined, never a number


def test_workspace_poses_cover_goals_in_front():
    from teachbot.perception.poses import sample_workspace_joints
    from teachbot.robots.arm.kinematics import fk_points

    q, group = sample_workspace_joints(200, np.random.default_rng(1))
    assert q.shape == (200, 4) and list(np.unique(group, return_counts=True)[1]) == [100, 60, 40]
    pts = fk_points(q)
    assert (pts[..., 2] > 0.0).all()
    az = np.degrees(np.arctan2(pts[group == "front", -1, 1], pts[group == "front", -1, 0]))
    assert az.min() < -60 and az.max() > 60  # both sides of the arm's front, not one region


def test_fixed_goal_from_the_command_line_is_parsed_or_named():
    from teachbot.envs.arm.reach import check_goal
    from teachbot.robots.arm.kinematics import WorkspaceError

    assert check_goal("0.12,-0.1,0.15") == pytest.approx([0.12, -0.1, 0.15])  # --set env.fixed_goal=...
    assert check_goal("[0.12, -0.1, 0.15]") == pytest.approx([0.12, -0.1, 0.15])
    with pytest.raises(WorkspaceError, match="expected 3 finite coordinates"):
        check_goal("0.1,x,0.2")


def test_teach_help_names_its_defaults_and_its_examples_fit_the_default_learner():
    import re

    from teachbot.agents.pets.latent_head import PETSHeadConfig
    from teachbot.commands.config import command_parser
    from teachbot.config import override
    from teachbot.pipelines.perception_run import agent_overrides
    from teachbot.pipelines.teach import DEFAULT_LEARNER, DEFAULT_STEPS, HEAD_OVERRIDES
    from teachbot.train import TrainConfig

    parser = command_parser("teach")
    helps = {a.dest: a.help or "" for a in parser._actions}
    assert f"default {DEFAULT_LEARNER}" in helps["learner"]
    assert f"{DEFAULT_LEARNER} {DEFAULT_STEPS[DEFAULT_LEARNER]}" in helps["steps"]
    examples = re.findall(r"([\w.]+)=(\w+)", helps["learner_set"])
    assert examples
    assert DEFAULT_LEARNER == "pets-head"
    teach_agent = {**agent_overrides(DEFAULT_LEARNER), **HEAD_OVERRIDES}  # what teach's default runs
    agent_cfg = override(PETSHeadConfig(), {k[len("agent.") :]: v for k, v in teach_agent.items()})
    for key, value in examples:  # each example is a setting the default learner (or trainer) has
        if key.startswith("agent."):
            override(agent_cfg, {key[len("agent.") :]: value})
        else:
            override(TrainConfig(), {key: value})
