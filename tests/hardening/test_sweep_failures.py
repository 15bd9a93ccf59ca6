"""sweep: bad ranges refused before Ray starts (one line naming them, no folder); a sweep whose
trials fail exits non-zero with the cause in one line; no terminal colour codes in its report."""

from __future__ import annotations

import pytest

from teachbot.cli import main
from teachbot.sweep import one_line_cause

SWEEP = ["sweep", "--env", "point-reach", "--agent", "random", "--steps", "20", "--set", "eval_episodes=1"]


@pytest.mark.parametrize(
    "param, word",
    [
        ("agent.lr=0.1,0.2", "unknown config key"),
        ("batchsize=8,16", "batchsize"),
        ("env.max_episode_steps=", "no values"),
        ("env.max_episode_steps=5,", "an empty value"),
        ("env.max_episode_steps=nan,5", "nan"),
        ("env.max_episode_steps=-3,5", "must be > 0"),
        ("env.max_epsode_steps=5,20", "did you mean max_episode_steps"),
    ],
)
def test_bad_ranges_are_refused_before_ray_starts(param, word, tmp_path, capsys):
    out = tmp_path / "sw"
    rc = main([*SWEEP, "--param", param, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_one_line_cause_takes_the_error_line_without_colour():
    ray_text = (
        "Failure # 1 (occurred at 2026-12-23)\n\x1b[36mray::ImplicitFunc.train()\x1b[39m (pid=1)\n"
        '  File "x.py", line 3, in f\n    raise ConfigError(...)\n'
        "teachbot.config.ConfigError: agent.actor_lr=inf: must be a finite number\n"
    )
    assert (
        one_line_cause(ray_text) == "teachbot.config.ConfigError: agent.actor_lr=inf: must be a finite number"
    )


@pytest.mark.slow
def test_a_sweep_whose_trials_all_fail_exits_non_zero(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = main(
        [
            *SWEEP,
            "--param",
            "env.max_episode_steps=5,6",
            "--metric",
            "no_such_figure",
            "--out",
            str(out),
            "--workers",
            "1",
        ]
    )
    err = capsys.readouterr().err
    assert (
        rc == 1
        and "2 of 2 trials failed" in err
        and "'no_such_figure' is not a final-evaluation figure" in err
    )
    report = (out / "report.md").read_text()
    assert "\x1b[" not in report and "2 of 2 trial(s) failed" in report


def test_an_experiment_whose_seed_fails_on_a_worker_exits_1_with_the_cause(monkeypatch, tmp_path, capsys):
    import teachbot.commands.experiment as cmd

    class RayTaskError(Exception):  # what ray.get raises for a worker's error
        __module__ = "ray.exceptions"

    def failing(*a, **k):
        raise RayTaskError(
            'ray::_run_one() (pid=7)\n  File "runner.py", line 1\n\x1b[31mValueError: seed 3: the env diverged\x1b[0m'
        )

    monkeypatch.setattr(cmd, "_run", failing)
    rc = main(["experiment", "pets-vs-ddpg", "--out", str(tmp_path / "e"), "--seeds", "1"])
    err = capsys.readouterr().err
    assert rc == 1 and "a seed failed: ValueError: seed 3: the env diverged" in err and "\x1b[" not in err
