"""Annotation: user rules, the file format, and the interactive session resuming from a scripted stdin."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from teachbot.agents.hitl.annotate import Annotations, action_index, expression_rule, label_all


def test_expression_rule_and_callable_rule():
    rule = expression_rule("'backward' if front < 25 else ('left' if right < left else 'forward')")
    readings = np.array([[10, 50, 60, 70], [50, 60, 20, 70], [50, 60, 80, 70]])
    np.testing.assert_array_equal(label_all(readings, rule), [1, 3, 0])
    np.testing.assert_array_equal(label_all(readings, lambda r: 2 if r[0] > 30 else "b"), [1, 2, 2])
    assert expression_rule("min(front, back) < 30 and 1 or 0")(np.array([20, 50, 1, 1])) == 1
    for bad in ("__import__('os')", "front.real", "open('x')", "[f for f in ()]", "frnt < 3", "front <"):
        with pytest.raises(ValueError):
            expression_rule(bad)
    with pytest.raises(ValueError):
        expression_rule("7")(np.zeros(4))  # 7 is no action
    assert [action_index(v) for v in ("f", "back", "R", "left", 2, "0")] == [0, 1, 2, 3, 2, 0]


def test_file_round_trip_and_bad_files(tmp_path):
    ann = Annotations.new(np.array([[1.0, 2, 3, 4], [5, 6, 7, 8]]), seed=3)
    ann.labels[1] = 2
    p = ann.save(tmp_path / "a.json")
    back = Annotations.load(p)
    np.testing.assert_array_equal(back.labels, [-1, 2])
    np.testing.assert_array_equal(back.readings, ann.readings)
    assert json.loads(p.read_text())["labels"] == [None, "right"]
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a teachbot-hitl-annotations"):
        Annotations.load(tmp_path / "bad.json")


def test_interactive_session_saves_every_label_and_resumes(tmp_path):
    from teachbot.commands.annotate import interactive

    readings = np.array([[10, 50, 60, 70], [50, 10, 60, 70], [50, 60, 10, 70], [50, 60, 70, 10]], float)
    path = tmp_path / "walk.json"
    Annotations.new(readings).save(path)
    out = io.StringIO()
    # label 1 as 'f', reject a typo, accept the rule's suggestion (Enter) for 2, then the input ends
    added = interactive(Annotations.load(path), str(path), io.StringIO("f\nzz\n\n"), out)
    assert added == 2 and "not an action" in out.getvalue()
    saved = Annotations.load(path)
    np.testing.assert_array_equal(saved.labels, [0, 0, -1, -1])  # suggestion for 'rear nearest' = forward
    # resume: starts at reading 3; undo it, relabel, quit before the last
    added = interactive(saved, str(path), io.StringIO("l\nu\nr\nq\n"), io.StringIO())
    assert added == 1
    np.testing.assert_array_equal(Annotations.load(path).labels, [0, 0, 2, -1])
    # and through the CLI, from a scripted stdin: the last reading
    import sys

    from teachbot.cli import main

    old = sys.stdin
    sys.stdin = io.StringIO("b\n")
    try:
        assert main(["annotate", "label", str(path)]) == 0
    finally:
        sys.stdin = old
    np.testing.assert_array_equal(Annotations.load(path).labels, [0, 0, 2, 1])


def test_cli_walk_rule_label_and_train_on_the_file(tmp_path, capsys):
    from teachbot.cli import main

    path = tmp_path / "walk.json"
    assert main(["annotate", "walk", "--out", str(path), "--steps", "30", "--seed", "2"]) == 0
    assert main(["annotate", "label", str(path), "--rule"]) == 0
    ann = Annotations.load(path)
    assert ann.done == 30 and ann.annotator == "Algorithm 2"
    assert main(["annotate", "label", str(path), "--expr", "bogus"]) == 2  # clear error, exit 2
    assert "unknown name 'bogus'" in capsys.readouterr().err
    from gymnasium import spaces

    from teachbot.agents.hitl.agent import HitlAgent, HitlConfig

    ag = HitlAgent(
        spaces.Box(0, 400, (12,), np.float32),
        spaces.Discrete(4),
        HitlConfig(annotations=str(path), pretrain_epochs=50),
        seed=0,
    )
    assert ag.pretrained is not None and len(ag.pretrained.losses) == 50
