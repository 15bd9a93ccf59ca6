"""Motor drivers (recording fake GPIO) and the camera -> policy -> safety -> motors grasper loop."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.envs.grasp_grid import GraspGridEnv
from teachbot.robots.base import RobotError
from teachbot.robots.camera import RenderCamera
from teachbot.robots.pi_arm.grasper import Grasper, GridWorld, action_target, preprocess
from teachbot.robots.pi_arm.motors import (
    ArmMotors,
    FakeGPIO,
    PWMJoint,
    StepperMotor,
    arm_safety,
    gpio_backend,
)


def test_stepper_pulses_and_direction_with_carry():
    g = FakeGPIO()
    m = StepperMotor(g, step_pin=5, dir_pin=6, steps_per_degree=7 / 1.8)
    assert m.move(10.0) == 39  # 10 deg * 3.889 = 38.9 -> 39 pulses
    assert g.rising_edges(5) == 39 and g.levels[6] is True
    n = sum(m.move(1.0) for _ in range(18))  # 18 x 3.889 = 70 exactly: the carry keeps the sum exact
    assert m.steps == 39 + n and abs(m.degrees - 28.0) < 0.5 / m.steps_per_degree + 1e-9
    m.move(-28.0)
    assert g.levels[6] is False and abs(m.degrees) <= 0.5 / m.steps_per_degree + 1e-9


def test_pwm_joint_window_comparator_mapping():
    g = FakeGPIO()
    j = PWMJoint(g, 12, lo=0.0, hi=90.0)
    assert j.set_angle(0.0) == pytest.approx(10.0)
    assert j.set_angle(45.0) == pytest.approx(50.0)
    assert j.set_angle(90.0) == pytest.approx(90.0)
    assert j.set_angle(200.0) == pytest.approx(90.0) and g.duty[12] == pytest.approx(90.0)


def test_arm_refuses_unsafe_targets_and_safety_limits_one_degree():
    with ArmMotors(gpio=FakeGPIO()) as arm:
        with pytest.raises(RobotError):
            arm.command(np.array([0.0, 45.0, 100.0, 0.0]))
        with pytest.raises(RobotError):
            arm.command(np.array([np.nan, 45.0, 0.0, 0.0]))
        s = arm_safety()
        cur = arm.read().positions
        safe = s.filter(np.array([30.0, 0.0, 0.0, 1.0]), cur)
        np.testing.assert_allclose(safe, [1.0, 44.0, 0.0, 1.0])
        arm.command(safe)
        np.testing.assert_allclose(arm.read().positions, [1.0 / 1.0, 44.0, 0.0, 1.0], atol=0.2)
    assert gpio_backend("auto").name in ("fake", "RPi.GPIO", "gpiozero")


def test_preprocess_recovers_the_sim_image_from_a_webcam_sized_frame():
    env = GraspGridEnv(10, render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    env.step(4)
    obs = env._obs()
    frame = env.render()
    np.testing.assert_array_equal(preprocess(frame, 10), obs)  # OpenCV path
    np.testing.assert_array_equal(preprocess(frame.astype(np.float32), 10), obs)  # numpy path
    pad = np.zeros((85, 83, 3), np.uint8)  # not a multiple of 10: centred crop, block means
    pad[2:82, 1:81] = frame[::1, ::1][:80, :80]
    assert preprocess(pad, 10).shape == (100,)
    assert action_target(0, np.array([0.0, 45, 0, 0]))[0] == 1.0 and action_target(6, np.zeros(4))[3] == 1.0


class CentringPolicy:
    """A hand-written controller on the image: centre the object at zoom 0, zoom in, grasp."""

    def act(self, obs: np.ndarray) -> tuple[int, bool]:
        im = obs.reshape(10, 10)
        cells = np.argwhere(im > 0.5)
        if len(cells) == 0:
            return 0, False
        r, c = cells.mean(0)
        if len(cells) == 1:
            if c < 4:
                return 0, False
            if c > 5:
                return 1, False
            if r < 4:
                return 2, False
            if r > 5:
                return 3, False
            return 4, False
        return 6, False


def test_grasper_loop_grasps_through_camera_safety_and_fake_motors():
    arm = ArmMotors(gpio=FakeGPIO())
    arm.connect()
    world = GridWorld(arm, grid=10, start=(0, 8))
    with RenderCamera(world.render, fps=200.0) as cam:
        g = Grasper(cam, arm, CentringPolicy(), world.safety(), grid=10, max_age=None)
        out = g.run(max_steps=40, grasped=world.grasped, settle_s=0.02)
    assert out["success"], (out, world.state())
    assert world.state()[2] == 1 and (world.state()[0], world.state()[1]) in {(4, 4), (4, 5), (5, 4), (5, 5)}
    assert out["steps"] >= 4 + 3 + 1 + 1  # 4 rows down, 3 cols left, zoom, grasp (some frames seen twice)
    assert arm.gpio.rising_edges(arm.pins.hip_step) > 0


def test_trained_exported_policy_grasps_through_the_real_loop(tmp_path):
    """Train 100 epochs in the sim, export float16, run the numpy policy on the fake arm + camera.

    The learned policy is near-optimal after 100 epochs (test_idk_experiment); through the camera loop
    it must grasp from at least 3 of 4 edge starts within 40 steps (a random policy: 3.4 % in 40 steps,
    measured over 3,000 episodes)."""
    from teachbot.agents.idk_dqn.agent import IdkDQNConfig
    from teachbot.embedded.export import export_agent
    from teachbot.embedded.qpolicy import QPolicy
    from teachbot.envs.grasp_grid import edge_starts
    from teachbot.experiments.idk import run_condition

    _, agent = run_condition(10, False, edge_starts(10, 100, seed=11), IdkDQNConfig(), seed=11)
    policy = QPolicy.load(str(export_agent(agent, tmp_path / "p.npz")), seed=0)
    wins = 0
    for start in [(0, 2), (9, 7), (3, 0), (6, 9)]:
        arm = ArmMotors(gpio=FakeGPIO())
        arm.connect()
        world = GridWorld(arm, 10, start)
        with RenderCamera(world.render, fps=200.0) as cam:
            out = Grasper(cam, arm, policy, world.safety(), 10, max_age=None).run(
                40, world.grasped, settle_s=0.02
            )
        wins += out["success"]
    assert wins >= 3
