"""The arena env and sim-rover against hand-computed geometry and kinematics; env contract."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from teachbot.envs.arena import make_arena
from teachbot.robots.rover.sim import SimRover
from teachbot.safety import InvalidActionError


def quiet_rover(**kw) -> SimRover:
    r = SimRover(sensor_noise=False, motion_noise=0.0, **kw)
    r.connect()
    return r


def test_sensor_geometry_at_known_poses():
    r = quiet_rover()
    r.reset(np.array([75.0, 75.0, math.pi / 2]))
    # centre of a 150 cm box, facing up: front/rear sensors 4.35 cm, side sensors 4.9 cm off centre
    np.testing.assert_allclose(r.ultrasonic(), [70.65, 70.65, 70.1, 70.1], atol=0.051)  # 1 mm resolution
    r.reset(np.array([30.0, 75.0, 0.0]))  # facing right, 30 cm from the left wall
    np.testing.assert_allclose(r.true_distances()[:2], [150 - 30 - 4.35, 30 - 4.35], atol=1e-9)


def test_track_kinematics_forward_and_pivot_turn():
    r = quiet_rover()
    r.reset(np.array([75.0, 75.0, math.pi / 2]))
    r.command(np.array([200.0, 200.0]))  # 200/400 * 50 cm/s * 0.25 s = 6.25 cm straight ahead
    np.testing.assert_allclose(r.pose, [75.0, 81.25, math.pi / 2], atol=1e-9)
    r.command(np.array([200.0, 0.0]))  # right turn: pivot about the stopped right track
    dth = -25.0 / 8.5 * 0.25  # omega = (vr - vl) / track
    assert r.pose[2] == pytest.approx(math.pi / 2 + dth, abs=1e-9)
    pivot = np.array([75.0 + 4.25, 81.25])  # the right track's contact line stays put
    assert np.linalg.norm(r.pose[:2] - pivot) == pytest.approx(4.25, abs=1e-9)


def test_collision_stops_the_robot_at_the_wall():
    r = quiet_rover()
    r.reset(np.array([75.0, 140.0, math.pi / 2]))  # 10 cm below the top wall, radius 6.5
    r.command(np.array([200.0, 200.0]))
    st = r.read()
    assert st.sensors["collision"][0] == 1.0
    assert r.pose[1] == pytest.approx(150.0 - 6.5, abs=1e-3)
    r.command(np.array([-200.0, -200.0]))  # backing off is free
    assert r.read().sensors["collision"][0] == 0.0 and r.pose[1] == pytest.approx(150 - 6.5 - 6.25, abs=1e-3)


def test_moving_obstacle_speed_is_70_percent_duty():
    r = quiet_rover(moving_obstacle=True)
    r.reset(np.array([75.0, 20.0, math.pi / 2]))
    x0 = r.obstacle[0]
    r.command(np.array([0.0, 0.0]))
    assert r.obstacle[0] - x0 == pytest.approx(0.7 * 50.0 * 0.25, abs=1e-9)  # PWM 280 of 400 for 0.25 s


def test_faults_sensor_and_motor():
    env = make_arena(faulty_sensor="rear", sensor_noise=False, motion_noise=0.0)
    clean = make_arena(sensor_noise=False, motion_noise=0.0)
    o, _ = env.reset(seed=0)
    c, _ = clean.reset(seed=0)
    diffs = []
    for _ in range(30):
        o, _, _, _, info = env.step(1)
        c, _, _, _, cinfo = clean.step(1)
        diffs.append(o[:4] - c[:4])
        assert info["min_sensor"] == pytest.approx(min(o[0], o[2], o[3]))  # the faulty one is excluded
    d = np.array(diffs)
    np.testing.assert_array_equal(d[:, [0, 2, 3]], 0)  # only the rear reading differs
    assert np.abs(d[:, 1]).max() <= 150 + 1e-6 and np.abs(d[:, 1]).std() > 20  # U(-150, 150), then 2-400 clip
    motor = make_arena(faulty_motor="left", sensor_noise=False, motion_noise=0.0)
    motor.reset(seed=0)
    motor.step(0)
    np.testing.assert_array_equal(motor.unwrapped.robot.pwm, [100.0, 200.0])  # left track at half speed


def test_observation_history_and_reward_is_u():
    env = make_arena()
    o0, _ = env.reset(seed=1)
    assert np.all(o0[4:] == 0)  # missing history is zero
    o1, r, _, _, info = env.step(0)
    np.testing.assert_array_equal(o1[4:8], o0[:4])
    o2, _, _, _, _ = env.step(3)
    np.testing.assert_array_equal(o2[4:8], o1[:4])
    np.testing.assert_array_equal(o2[8:], o0[:4])
    from teachbot.envs.arena import distance_gain

    assert r == pytest.approx(float(distance_gain(o0[:4], o1[:4])))


def test_continuous_levels():
    env = make_arena(continuous=True, sensor_noise=False, motion_noise=0.0, start="centre")
    env.reset(seed=0)
    for act, pwm in (
        ([0.05, 0, 0, 0], [0, 0]),
        ([0.15, 0, 0, 0], [100, 100]),
        ([0, 0.3, 0, 0], [-200, -200]),
        ([0, 0, 0.9, 0.2], [300, 0]),
        ([0, 0, 0.2, 0.58], [0, 300]),
    ):
        env.step(np.array(act, np.float32))
        np.testing.assert_array_equal(env.unwrapped.robot.pwm, pwm)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"continuous": True},
        {"moving_obstacle": True, "faulty_sensor": "left"},
        {"faulty_motor": "right", "history": 1, "start": "bottom-right"},
    ],
)
def test_env_contract(kw):
    env = make_arena(**kw)
    check_env(env.unwrapped, skip_render_check=True)
    a, _ = env.reset(seed=5)
    b, _ = make_arena(**kw).reset(seed=5)
    np.testing.assert_array_equal(a, b)
    for bad in (
        (np.nan, 7, -1, [0, 1], "forward")
        if not kw.get("continuous")
        else (np.array([np.nan, 0, 0, 0]), np.zeros(3), None)
    ):
        with pytest.raises(InvalidActionError):
            env.step(bad)
    rng = np.random.default_rng(0)
    robot = env.unwrapped.robot
    for i in range(300):
        a = rng.uniform(-1e6, 1e6, 4).astype(np.float32) if kw.get("continuous") else int(rng.integers(4))
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs) and np.isfinite(r)
        assert np.all(np.abs(robot.pwm) <= 400)
        if trunc:
            env.reset(seed=i)


def test_gymnasium_make():
    env = gym.make("teachbot/Arena-v0", start="bottom-centre")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,)
