"""One way to pick a robot: specs, dict configs and drivers through the robot registry."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.registry import UnknownNameError, make_env
from teachbot.robots.point import SimPointRobot
from teachbot.robots.rover.serial import SerialRover
from teachbot.robots.rover.sim import SimRover
from teachbot.robots.spec import make_robot, resolve


def test_short_specs_resolve_per_family():
    assert resolve("sim", "rover") == ("sim-rover", None, {})
    assert resolve("serial:/dev/ttyACM0", "rover") == ("serial-rover", "/dev/ttyACM0", {})
    assert resolve("sim", "arm") == ("sim-arm", None, {})
    assert resolve("sim-real:3", "arm") == ("sim-real-arm", "3", {})
    assert resolve("rest:http://10.0.0.2:8765", "arm") == ("fk-rest-arm", "http://10.0.0.2:8765", {})
    assert resolve("http://10.0.0.2:8765", "arm") == ("fk-rest-arm", "http://10.0.0.2:8765", {})
    assert resolve("pi-gpio", "pi-arm") == ("pi-arm", None, {"gpio": "auto"})
    assert resolve("sim-point", "point") == ("sim-point", None, {})  # a registered name as is


def test_make_robot_builds_drivers_with_the_envs_defaults_and_the_specs_keys():
    r = make_robot({"type": "sim", "motion_noise": 0.0}, "rover", {"width_cm": 200.0, "step_ms": 100})
    assert isinstance(r, SimRover) and r.width == 200.0 and r.motion_noise == 0.0
    s = make_robot("serial:/dev/null@57600", "rover", {"step_ms": 100, "width_cm": 200.0})
    assert isinstance(s, SerialRover) and (s.port, s.baudrate, s.step_ms) == ("/dev/null", 57600, 100)
    p = SimPointRobot()
    assert make_robot(p, "point") is p and isinstance(make_robot(None, "point"), SimPointRobot)
    pi = make_robot("pi-fake", "pi-arm")  # the Pi arm on the recording fake GPIO
    pi.connect()
    assert type(pi.gpio).__name__ == "FakeGPIO" and pi.read().positions.tolist() == [0.0, 45.0, 0.0, 0.0]
    pi.close()


def test_a_bad_spec_names_itself_and_the_known_ones():
    with pytest.raises(UnknownNameError, match="robot='warp:9'.*rover.*serial.*sim"):
        make_robot("warp:9", "rover")
    with pytest.raises(ValueError, match="needs a 'type'"):
        make_robot({"motion_noise": 0.0}, "rover")
    with pytest.raises(TypeError, match="expected a spec string"):
        make_robot(3.5, "rover")  # type: ignore[arg-type]


def test_envs_take_robot_specs():
    a = make_env("arena", robot={"type": "sim", "sensor_noise": False, "motion_noise": 0.0})
    b = make_env("arena", robot=SimRover(sensor_noise=False, motion_noise=0.0))
    np.testing.assert_array_equal(a.reset(seed=1)[0], b.reset(seed=1)[0])
    for act in (0, 2, 0, 3):
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    assert isinstance(make_env("point-reach", robot="sim").unwrapped.robot, SimPointRobot)
    with pytest.raises(ValueError, match="moving_obstacle is part of the robot's world"):
        make_env("arena", robot="serial:/dev/null", moving_obstacle=True)


def test_arm_reach_real_is_arm_reach_on_the_sim_real_spec():
    a = make_env("arm-reach-real", real_seed=2)
    b = make_env("arm-reach", robot="sim-real:2")
    oa, ob = a.reset(seed=4)[0], b.reset(seed=4)[0]
    np.testing.assert_array_equal(oa["observation"], ob["observation"])
    act = np.full(4, 0.5, np.float32)
    for _ in range(3):
        np.testing.assert_array_equal(a.step(act)[0]["observation"], b.step(act)[0]["observation"])


def test_deploy_and_record_take_rover_specs_too(tmp_path):
    """deploy / record are not arm-only: a rover run deploys on the sim rover and on the serial
    rover (the pty fake of the firmware), and record reads a rover's sensors."""
    import json

    from teachbot.cli import main
    from teachbot.datasets import read_steps
    from teachbot.robots.rover.fake import FakeRover
    from teachbot.train import Trainer

    run = tmp_path / "run"
    Trainer(
        "arena", "random", run, {"steps": 20, "eval_every": 0, "eval_episodes": 1, "progress": False}
    ).train()
    assert main(["deploy", str(run), "--robot", "sim", "--episodes", "2", "--out", str(tmp_path / "d")]) == 0
    sim = json.loads((tmp_path / "d/robot/deploy.json").read_text())
    assert sim["n"] == 2 and all(e["steps"] == 50 for e in sim["episodes"])
    with FakeRover(SimRover()) as fake:
        rc = main(
            [
                "deploy",
                str(run),
                "--robot",
                f"serial:{fake.port}",
                "--episodes",
                "1",
                "--out",
                str(tmp_path / "s"),
            ]
        )
        assert rc == 0 and any(r.startswith("M ") for r in fake.received)  # it drove over the wire
        assert main(["eval", str(run), "--episodes", "1", "--robot", f"serial:{fake.port}"]) == 0
    ev = json.loads(next(run.glob("eval_arena_*.json")).read_text())
    assert ev["returns"][0] == sim["episodes"][0]["ret"]  # eval --robot: the same seeds as deploy
    serial = json.loads((tmp_path / "s/robot/deploy.json").read_text())
    # same seeds, same random agent checkpoint: the wire rover does what the in-process one did
    assert serial["episodes"][0]["ret"] == sim["episodes"][0]["ret"]
    out = tmp_path / "rec"
    rc = main(
        [
            "record",
            "--robot",
            "sim",
            "--env",
            "arena",
            "--camera",
            "none",
            "--out",
            str(out),
            "--steps",
            "3",
            "--hz",
            "50",
        ]
    )
    assert rc == 0
    rows = read_steps(next(out.glob("episode_*")))
    assert len(rows) == 3 and len(rows[0]["sensor_ultrasonic"]) == 4
