"""``record --drive ik --goal``: scripted demonstrations of reaching a goal the user names."""

from __future__ import annotations

import numpy as np

from teachbot.cli import main


def test_record_drives_the_fake_arm_to_a_named_goal(tmp_path, arm_server, capsys):
    """``record --drive ik --goal``: every episode starts at a random pose and ends at the goal."""
    from teachbot.datasets import load_dataset
    from teachbot.robots.arm.kinematics import fk_points

    out = tmp_path / "rec"
    argv = ["record", "--robot", arm_server.url, "--camera", "none", "--out", str(out), "--episodes", "2",
            "--steps", "90", "--hz", "200", "--drive", "ik", "--goal", "0.12,-0.1,0.15"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    eps = load_dataset(out)
    assert len(eps) == 2
    for e in eps:
        q = e.states["positions"]
        tool_end = fk_points(q[-1])[-1]
        assert np.linalg.norm(tool_end - [0.12, -0.1, 0.15]) < 0.02
        assert np.linalg.norm(fk_points(q[0])[-1] - [0.12, -0.1, 0.15]) > 0.03  # it started elsewhere
    assert main(argv[:-4] + ["--goal", "0.12,-0.1,0.15"]) == 2  # a goal without --drive ik
    assert "add --drive ik" in capsys.readouterr().err
