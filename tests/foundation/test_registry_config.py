"""Registry, config overrides and CLI error handling."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import gymnasium
import pytest

import teachbot
from teachbot.config import ConfigError, check, field, override, split_overrides
from teachbot.registry import UnknownNameError, entries, gym_id_for, make, make_env
from teachbot.train import TrainConfig


def test_unknown_names_list_the_known_ones():
    with pytest.raises(UnknownNameError) as e:
        make("agent", "no-such-agent")
    assert "no-such-agent" in str(e.value) and "random" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        make_env("NoSuchEnv-v9")
    assert "point-reach" in str(e.value)


def test_every_env_is_a_gymnasium_id():
    assert gym_id_for("arm-reach") == "teachbot/ArmReach-v0"
    for name, e in entries("env").items():
        assert e.gym_id in gymnasium.registry, name
    env = gymnasium.make("teachbot/PointReach-v0")
    obs, _ = env.reset(seed=1)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}


def test_make_env_accepts_third_party_gymnasium_ids():
    env = make_env("Pendulum-v1")
    assert env.action_space.shape == (1,)


def test_override_coerces_and_validates():
    cfg = override(TrainConfig(), {"steps": "500", "her_strategy": "future", "progress": "false"})
    assert cfg.steps == 500 and cfg.her_strategy == "future" and cfg.progress is False
    with pytest.raises(ConfigError, match="steps=-1"):
        override(TrainConfig(), {"steps": "-1"})
    with pytest.raises(ConfigError, match="unknown config key 'stepz'"):
        override(TrainConfig(), {"stepz": "5"})
    with pytest.raises(ConfigError, match="her_strategy"):
        override(TrainConfig(), {"her_strategy": "sometimes"})
    with pytest.raises(ConfigError, match="expected int"):
        override(TrainConfig(), {"steps": "many"})
    with pytest.raises(ConfigError, match="expected key=value"):
        split_overrides(["lr"])


def test_config_dataclass_helpers():
    @dataclasses.dataclass(frozen=True)
    class C:
        lr: float = field(1e-3, "learning rate")
        sizes: tuple[int, ...] = field((256, 256), "hidden sizes")

        def __post_init__(self):
            check(self.lr > 0, "lr", self.lr, "must be > 0")

    c = override(C(), {"sizes": "64,32", "lr": "3e-4"})
    assert c.sizes == (64, 32) and c.lr == pytest.approx(3e-4)
    with pytest.raises(ConfigError, match=r"agent\.lr=-1\.0: must be > 0"):
        override(C(), {"lr": "-1"}, prefix="agent.")


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "teachbot.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_bad_values_exit_2_naming_the_field(tmp_path):
    r = _cli(
        "train", "--env", "point-reach", "--agent", "random", "--out", str(tmp_path / "a"), "--set", "lr=-1"
    )
    assert r.returncode == 2 and "'lr'" in r.stderr
    r = _cli(
        "train",
        "--env",
        "point-reach",
        "--agent",
        "random",
        "--out",
        str(tmp_path / "b"),
        "--set",
        "steps=-5",
    )
    assert r.returncode == 2 and "steps=-5" in r.stderr
    r = _cli("train", "--env", "nope-env", "--agent", "random", "--out", str(tmp_path / "c"))
    assert r.returncode == 2 and "nope-env" in r.stderr
    r = _cli(
        "train",
        "--env",
        "point-reach",
        "--agent",
        "random",
        "--out",
        str(tmp_path / "d"),
        "--set",
        "env.bogus=1",
    )
    assert r.returncode == 2 and "env.bogus" in r.stderr
    r = _cli("eval", str(tmp_path / "missing"))
    assert r.returncode == 2 and "not a teachbot run directory" in r.stderr


def test_cli_help_on_every_subcommand():
    import argparse

    from teachbot.cli import build_parser

    r = _cli("--help")
    assert r.returncode == 0
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    subs = list(action.choices)
    assert {"list", "train", "eval", "experiment", "report"} <= set(subs)
    for s in subs:
        h = _cli(s, "--help")
        assert h.returncode == 0 and "usage: teachbot" in h.stdout, s


def test_cli_list_names_every_registered_thing():
    r = _cli("list")
    assert r.returncode == 0
    for kind in ("env", "agent", "robot", "experiment"):
        for name in entries(kind):
            assert name in r.stdout
    assert teachbot.__version__
