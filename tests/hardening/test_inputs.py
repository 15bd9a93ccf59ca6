"""Every input checked up front: one line naming the bad value, exit 2, nothing written; the
subcommand's own usage (with "did you mean") on a malformed command; no abbreviations."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from teachbot.cli import main

LONG = "é" * 200  # 400 bytes of UTF-8: longer than a file name may be

CASES = {
    "seed -1": (["train", "--env", "point-reach", "--agent", "random", "--seed", "-1"], "--seed -1"),
    "seed 2**70": (["train", "--env", "point-reach", "--agent", "random", "--seed", str(2**70)], str(2**70)),
    "port 70000": (["robot", "serve-fake", "--port", "70000"], "--port 70000"),
    "hz 0": (["record", "--robot", "fake", "--camera", "x", "--out", "d", "--hz", "0"], "--hz 0"),
    "hz -5": (["record", "--robot", "fake", "--camera", "x", "--out", "d", "--hz", "-5"], "--hz -5"),
    "hz nan": (["record", "--robot", "fake", "--camera", "x", "--out", "d", "--hz", "nan"], "--hz nan"),
    "duration -1": (
        ["record", "--robot", "fake", "--camera", "x", "--out", "d", "--duration", "-1"],
        "--duration -1",
    ),
    "steps 0": (["train", "--env", "point-reach", "--agent", "random", "--steps", "0"], "--steps 0"),
    "episodes -2": (["eval", "RUN", "--episodes", "-2"], "--episodes -2"),
    "make-demos size 0": (["perception", "make-demos", "--out", "d", "--size", "0"], "--size 0"),
    "make-demos size 100000": (
        ["perception", "make-demos", "--out", "d", "--size", "100000"],
        "--size 100000",
    ),
    "long non-ASCII out": (
        ["train", "--env", "point-reach", "--agent", "random", "--out", LONG],
        "400 bytes",
    ),
    "set noeq": (["eval", "RUN", "--set", "noeq"], "noeq"),
    "actor_lr inf": (
        ["train", "--env", "point-reach", "--agent", "ddpg", "--set", "agent.actor_lr=inf"],
        "inf",
    ),
    "max_episode_steps -3": (
        ["train", "--env", "point-reach", "--agent", "random", "--set", "env.max_episode_steps=-3"],
        "max_episode_steps=-3",
    ),
    "lr did you mean": (
        ["train", "--env", "point-reach", "--agent", "ddpg", "--set", "agent.lr=0.1"],
        "did you mean actor_lr, critic_lr",
    ),
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs") / "run"
    assert (
        main(
            [
                "train",
                "--env",
                "point-reach",
                "--agent",
                "random",
                "--steps",
                "5",
                "--out",
                str(d),
                "--set",
                "progress=false",
                "--set",
                "eval_episodes=1",
            ]
        )
        == 0
    )
    return d


@pytest.mark.parametrize("name", list(CASES))
def test_a_bad_value_is_one_line_naming_it(name, run_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv, word = CASES[name]
    argv = [str(run_dir) if a == "RUN" else a for a in argv]
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert rc == 2 and "Traceback" not in err and len(lines) == 1, err
    assert word in lines[0], lines[0]
    assert not any(tmp_path.iterdir())  # nothing written (no half-made folder)


def test_toml_true_and_non_utf8_config_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.toml").write_text("[env]\nmax_episode_steps = true\n")
    (tmp_path / "b.toml").write_bytes(b"steps = \xff\xfe\n")
    for f, word in (("t.toml", "max_episode_steps=True"), ("b.toml", "not UTF-8")):
        rc = main(["train", "--env", "point-reach", "--agent", "random", "--config", f, "--out", "o"])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, usage, hint",
    [
        (["train", "--stepz", "5"], "usage: teachbot train", "did you mean --steps"),
        (["train", "--step", "5"], "usage: teachbot train", "did you mean --steps"),  # no abbreviations
        (["trian"], "usage: teachbot ", "did you mean train"),
        (["annotate", "shwo", "x"], "usage: teachbot annotate", "did you mean show"),
    ],
)
def test_a_malformed_command_prints_its_own_usage_and_a_suggestion(argv, usage, hint, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(usage) and hint in err and "Traceback" not in err, err


def test_a_port_in_use_is_one_line(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main(["robot", "serve-fake", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert f"127.0.0.1:{port}: in use by another program" in err and "Traceback" not in err


def test_an_edited_config_json_and_another_envs_spaces_are_refused(run_dir, capsys):
    cfg = json.loads((run_dir / "config.json").read_text())
    assert main(["eval", str(run_dir), "--episodes", "1", "--env", "arm-reach"]) == 2
    assert "differ from the run's env 'point-reach'" in capsys.readouterr().err
    (run_dir / "config.json").write_text(json.dumps({**cfg, "env": "arm-reach"}))
    try:
        assert main(["eval", str(run_dir), "--episodes", "1"]) == 2
        assert "trained with 'point-reach' (config.json edited?)" in capsys.readouterr().err
    finally:
        (run_dir / "config.json").write_text(json.dumps(cfg))


@pytest.mark.parametrize(
    "content, word",
    [
        ("[1, 2]", "a JSON list, not an object"),
        ('{"format": "teachbot-hitl-annotations/1", "readings_cm": [[1, 2, 3, 4]]}', "no 'labels' list"),
        (
            '{"format": "teachbot-hitl-annotations/1", "readings_cm": [[-500, 2, 3, 4]], "labels": [null]}',
            "ranges must be finite and in 0..1000 cm",
        ),
        (
            '{"format": "teachbot-hitl-annotations/1", "readings_cm": [[NaN, 2, 3, 4]], "labels": [null]}',
            "ranges must be finite and in 0..1000 cm",
        ),
    ],
)
def test_damaged_annotation_files(content, word, tmp_path, capsys):
    f = tmp_path / "a.json"
    f.write_text(content)
    assert main(["annotate", "show", str(f)]) == 2
    err = capsys.readouterr().err
    assert word in err and "a.json" in err and len(err.strip().splitlines()) == 1


def test_a_huge_expression_gives_a_short_message(tmp_path, capsys):
    f = tmp_path / "a.json"
    f.write_text('{"format": "teachbot-hitl-annotations/1", "readings_cm": [[1, 2, 3, 4]], "labels": [null]}')
    assert main(["annotate", "label", str(f), "--expr", "front+" * 100_000 + "1"]) == 2
    err = capsys.readouterr().err
    assert "longer than 2000 characters" in err and len(err) < 400


def test_truncated_dataset_meta(tmp_path, capsys):
    ds = tmp_path / "ds"
    (ds / "ep0").mkdir(parents=True)
    (ds / "dataset.json").write_text('{"format": "teachbot-dataset/1", "episodes": ["ep0"]}')
    (ds / "ep0" / "meta.json").write_text('{"status": "o')
    rc = main(["dataset", "to-lerobot", str(ds), str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "meta.json" in err or "dataset.json" in err
