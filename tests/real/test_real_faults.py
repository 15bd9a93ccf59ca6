"""Faults that lose nothing: each gives a clear error or a lockdown, a stop, the episode on disk, no hang.

Every test drives arm-reach-rest over real HTTP on loopback against the fake server (MuJoCo arm with
the perturbed "real" dynamics), logs with the deploy loop (steps flushed as they happen), injects
the fault at a known step and checks: the exception (or lockdown), the stop the server received,
the episode folder (meta.json status + reason, steps.jsonl rows up to the fault), and the time.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from teachbot.commands.deploy import run_episodes
from teachbot.datasets import load_episode, read_steps
from teachbot.envs.arm.reach import ACTION_SCALE
from teachbot.registry import make_env
from teachbot.robots.base import RobotError, RobotTimeout

FAULT_AT = 6  # the fault is injected before the 7th action


class ScriptedPolicy:
    """The analytic IK policy with a hook run before step ``at`` (inject a fault, kill the server...)."""

    def __init__(self, at: int = -1, hook=None, action_scale: float = ACTION_SCALE):
        from teachbot.robots.arm.ik_policy import IKPolicy

        self.ik, self.at, self.hook, self.t = IKPolicy(action_scale), at, hook, 0

    def act(self, obs, explore=False):
        if self.t == self.at and self.hook is not None:
            self.hook()
        self.t += 1
        return self.ik.act(obs)


# `python -m teachbot.cli` would import cli twice (as __main__ and teachbot.cli); call main() instead
CLI = [sys.executable, "-c", "import sys; from teachbot.cli import main; sys.exit(main(sys.argv[1:]))"]


def _env(url, **kw):
    kw.setdefault("goal_mode", "front")
    kw.setdefault("max_episode_steps", 20)
    return make_env("arm-reach-rest", url=url, **kw)


def _check_episode(out, status, reason_re, min_rows):
    import re

    ep = out / "episode_0000"
    meta = json.loads((ep / "meta.json").read_text())
    assert re.fullmatch(status, meta["status"]), meta
    assert re.search(reason_re, meta["reason"]), meta["reason"]
    rows = read_steps(ep)
    assert len(rows) >= min_rows and rows[0]["i"] == 0
    loaded = load_episode(ep)
    assert loaded.states["positions"].shape == (len(rows), 4)
    summary = json.loads((out / "deploy.json").read_text())
    assert re.fullmatch(status, summary["episodes"][-1]["status"])
    return rows


def test_server_killed_mid_episode(tmp_path):
    proc = subprocess.Popen(
        [*CLI, "robot", "serve-fake", "--port", "0", "--real"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()  # "fake arm: serving on http://127.0.0.1:PORT"
        assert line.startswith("fake arm: serving on"), line + proc.stderr.read()
        env = _env(line.split()[4], watchdog_s=None)
        robot = env.unwrapped.robot
        policy = ScriptedPolicy(FAULT_AT, lambda: (proc.send_signal(signal.SIGKILL), proc.wait(5)))
        t = time.monotonic()
        with pytest.raises(RobotError, match="Connect|refused|unreachable"):
            run_episodes(env, policy, 1, seed=0, out=tmp_path)
        took = time.monotonic() - t
        assert robot.calls["stops"] >= 1 and not robot.last_stop_ok  # a stop was sent; nobody answered
        env.close()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)
    rows = _check_episode(tmp_path, "timeout|error", r"ConnectError|refused", FAULT_AT + 1)
    assert len(rows) == FAULT_AT + 1  # the reset row + 6 steps: every step before the kill is on disk
    assert took < 8.0  # read retries 0.05 + 0.1 + 0.2 s of backoff; startup of the env excluded


def test_200ms_latency_completes_slowly_and_short_timeouts_fail_clearly(tmp_path, arm_server):
    env = _env(arm_server.url, max_episode_steps=4)
    arm_server.faults(latency_s=0.2)
    t = time.monotonic()
    res = run_episodes(env, ScriptedPolicy(), 1, seed=0, out=tmp_path / "slow")
    took = time.monotonic() - t
    env.close()
    assert res["episodes"][0]["status"] == "ok" and res["episodes"][0]["steps"] == 4
    assert took >= 4 * 2 * 0.2  # every step is a move and a status call, each 200 ms later
    assert took < 10.0

    arm_server.faults()
    env = _env(arm_server.url, timeout=0.1, read_retries=1, backoff_s=0.01)
    t = time.monotonic()
    with pytest.raises(RobotError, match="ReadTimeout|not confirmed|unreachable"):
        run_episodes(
            env, ScriptedPolicy(FAULT_AT, lambda: arm_server.faults(latency_s=0.2)), 1, 0, tmp_path / "fast"
        )
    assert time.monotonic() - t < 4.0
    assert env.unwrapped.robot.last_stop_ok  # the stop client's 1 s timeout outlasts the latency
    env.close()
    assert arm_server.stats()["stops"] >= 1
    _check_episode(tmp_path / "fast", r"timeout|error", r"Timeout|not confirmed|unreachable", FAULT_AT + 1)


def test_malformed_replies_are_retried_then_fail_clearly(tmp_path, arm_server):
    env = _env(arm_server.url)
    arm_server.faults(malformed_rate=0.2, paths=["/state", "/status"], seed=1)
    res = run_episodes(env, ScriptedPolicy(), 1, seed=0, out=tmp_path / "some")
    assert res["episodes"][0]["status"] == "ok" and env.unwrapped.robot.calls["read_retries"] > 0
    s = arm_server.stats()
    assert s["duplicates"] == 0 and s["moves"] == 1 + 20  # one reset move to the start pose + 20 steps

    def garble():
        arm_server.faults(malformed_rate=1.0, paths=["/state", "/status"])

    t = time.monotonic()
    with pytest.raises(RobotError, match="malformed JSON"):
        run_episodes(env, ScriptedPolicy(FAULT_AT, garble), 1, seed=0, out=tmp_path / "all")
    assert time.monotonic() - t < 3.0
    env.close()
    assert arm_server.stats()["stops"] >= 1
    _check_episode(tmp_path / "all", "error", "malformed JSON", FAULT_AT + 1)


def test_motion_that_never_ends_times_out_with_stop(tmp_path, arm_server):
    # 2 s, not less: under load (CI beside other work) an ordinary move took > 0.5 s and timed out at
    # step 1 instead of at the stuck step FAULT_AT, so the test checked the machine, not the fault
    env = _env(arm_server.url, move_timeout=2.0)
    t = time.monotonic()
    with pytest.raises(RobotTimeout, match="did not finish within 2.00 s; stop sent"):
        run_episodes(
            env, ScriptedPolicy(FAULT_AT, lambda: arm_server.faults(stuck=True)), 1, seed=0, out=tmp_path
        )
    assert time.monotonic() - t < 2.0 + 3.0  # the timeout itself + FAULT_AT ordinary moves, with slack
    assert arm_server.stats()["stops"] >= 1 and not arm_server.arm.moving
    env.close()
    _check_episode(tmp_path, "timeout", "did not finish", FAULT_AT + 1)


def test_over_current_locks_down_with_a_safe_stop(tmp_path, arm_server):
    env = _env(arm_server.url)
    # 5 A over the 4.2 limit of the env, under the server's 8 A trip: the client's lockdown acts
    res = run_episodes(
        env, ScriptedPolicy(FAULT_AT, lambda: arm_server.faults(overcurrent=5.0)), 2, 0, tmp_path
    )
    env.close()
    ep = res["episodes"]
    assert len(ep) == 1 and ep[0]["status"] == "lockdown" and ep[0]["steps"] == FAULT_AT + 1
    assert "over limit" in ep[0]["reason"]
    assert arm_server.stats()["stops"] >= 1
    rows = _check_episode(tmp_path, "lockdown", "over limit", FAULT_AT + 2)
    assert rows[-1]["lockdown"] is True and min(rows[-1]["currents"]) >= 5.0


def test_over_current_past_the_servo_trip_is_a_clear_error(tmp_path, arm_server):
    env = _env(arm_server.url, effort_limit=None)  # no client lockdown: the arm's own overload acts
    with pytest.raises(RobotError, match="overload"):
        run_episodes(
            env, ScriptedPolicy(FAULT_AT, lambda: arm_server.faults(overcurrent=9.0)), 1, 0, tmp_path
        )
    env.close()
    _check_episode(tmp_path, "error", "overload", FAULT_AT + 1)


def test_ctrl_c_sends_stop_and_closes_the_episode(tmp_path, arm_server):
    env = _env(arm_server.url)

    def interrupt():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_episodes(env, ScriptedPolicy(FAULT_AT, interrupt), 1, 0, tmp_path)
    # the policy raised before its action reached the env: the deploy loop closed the episode
    _check_episode(tmp_path, "interrupted", "KeyboardInterrupt", FAULT_AT + 1)
    stops = arm_server.stats()["stops"]
    with pytest.raises(KeyboardInterrupt):  # inside a step the env itself sends the stop
        env.unwrapped._guarded(interrupt)
    assert arm_server.stats()["stops"] == stops + 1
    env.close()


def test_watchdog_stops_the_arm_when_calls_stop(arm_server):
    env = _env(arm_server.url, watchdog_s=0.3)
    obs, _ = env.reset(seed=0)
    env.step(env.action_space.sample())
    stops = arm_server.stats()["stops"]
    time.sleep(0.7)  # the caller hangs: no call for > 0.3 s
    assert arm_server.stats()["stops"] == stops + 1  # exactly one stop per silence
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info.get("watchdog_stop") is True
    env.close()


@pytest.mark.slow
def test_10000_random_actions_give_zero_limit_violations_at_the_server(arm_server):
    """Uniform actions x 1e3 (clipped by validate_action, then by the safety layer) for 10,000 steps."""
    env = _env(arm_server.url, goal_mode="sphere", max_episode_steps=100, move_ticks=1)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for i in range(10_000):
        a = rng.uniform(-1, 1, 4) * (1e3 if rng.random() < 0.5 else 1.0)
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset(seed=i)
    env.close()
    s = arm_server.stats()
    assert s["violations"] == 0 and s["duplicates"] == 0
    assert s["moves"] >= 10_000  # every action reached the server as a move
    q = np.asarray(arm_server.arm.state.positions)
    assert np.isfinite(q).all()
