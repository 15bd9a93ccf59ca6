"""Top-down frames of ``arena``, ``point-reach`` and ``nav-marker`` (render_mode="rgb_array"): geometry checked at
known pixels, the env's frame = the drawing of what its sensors read, bad arguments refused, and
``eval --video``'s recorder writing a filmstrip for each env."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachbot.envs.arena import make_arena
from teachbot.envs.nav.marker import make_nav_marker
from teachbot.envs.point import make_point_reach
from teachbot.envs.topdown import BEAM, BG, GOAL, HIT, ROBOT, Canvas, draw_arena, draw_nav, draw_point
from teachbot.robots.rover.fake import FakeRover
from teachbot.robots.rover.sim import SimRover


def colour_at(img: np.ndarray, c: Canvas, x: float, y: float) -> tuple[int, ...]:
    col, row = c.px(x, y)
    return tuple(int(v) for v in img[row, col])


def test_canvas_maps_world_to_pixels_with_y_up():
    c = Canvas(0.0, 150.0, 0.0, 150.0, (320, 320))
    (x0, y0), (x1, y1) = c.px(0, 0), c.px(150, 150)
    assert x1 - x0 == pytest.approx(150 * c.scale, abs=1) and y0 - y1 == pytest.approx(150 * c.scale, abs=1)
    assert y0 > y1  # world y up = image row down
    assert c.px(75, 75) == (round((x0 + x1) / 2), round((y0 + y1) / 2))
    for bad in ((10, 320), (320, 5000)):
        with pytest.raises(ValueError, match="render_size"):
            Canvas(0, 1, 0, 1, bad)


def test_arena_frame_shows_robot_and_beams_at_their_read_lengths():
    pose = np.array([75.0, 40.0, math.pi / 2])  # facing up (+y)
    readings = np.array([60.0, 20.0, 30.0, 45.0])  # front, rear, right, left [cm]
    img = draw_arena(150, 150, readings, pose=pose, size=(400, 400))
    c = Canvas(0, 150, 0, 150, (400, 400))
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    assert colour_at(img, c, 75, 37) == ROBOT  # the body behind its centre (a white heading tick ahead)
    assert colour_at(img, c, 75, 43) == (255, 255, 255)
    off = (4.35, 4.35, 4.9, 4.9)
    dirs = [(0, 1), (0, -1), (1, 0), (-1, 0)]  # front up, rear down, right +x, left -x
    for k, (dx, dy) in enumerate(dirs):
        start = np.array([75.0, 40.0]) + off[k] * np.array([dx, dy])
        inside = start + 0.8 * readings[k] * np.array([dx, dy])  # on the beam, past the body
        beyond = start + (readings[k] + 6.0) * np.array([dx, dy])  # past the beam's end
        assert colour_at(img, c, *inside) == BEAM, k
        assert colour_at(img, c, *beyond) != BEAM, k
    hit = draw_arena(150, 150, readings, pose=pose, collision=True, size=(400, 400))
    assert colour_at(hit, c, 75, 37) == HIT


def test_arena_without_pose_draws_the_sensor_only_view():
    img = draw_arena(150, 150, np.array([100.0, 50.0, 50.0, 50.0]), pose=None, size=(200, 200))
    c = Canvas(-110, 110, -110, 110, (200, 200))  # reach = max reading + 10 cm
    assert colour_at(img, c, 0, -3) == ROBOT  # the robot at the centre, heading up
    assert colour_at(img, c, 0, 4.35 + 80) == BEAM  # the 100 cm front beam
    with pytest.raises(ValueError, match="4 values"):
        draw_arena(150, 150, np.zeros(3))


def test_arena_env_frame_is_the_drawing_of_its_observation_with_the_faulty_sensor():
    env = make_arena(render_mode="rgb_array", faulty_sensor="left", render_size=(240, 240))
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()
    env.reset(seed=3)
    for a in (0, 0, 2, 0, 3, 1):
        env.step(a)
    frame = env.render()
    s = env.robot_state
    assert frame.shape == (240, 240, 3)
    assert len(env._path) == 7  # reset + 6 steps
    # the frame is the drawing of the readings the learner saw (the faulty left one included) ...
    task = env.task
    kw = dict(
        pose=s.sensors["pose"],
        path=env._path,
        collision=bool(env._last["collision"]),
        starts=[
            np.array([25.0, 20.0]),
            np.array([75.0, 20.0]),
            np.array([125.0, 20.0]),
            np.array([75.0, 75.0]),
        ],
        caption=f"step 6  U {env._last['U']:+.1f} cm  hits {env._last['collisions']}  faulty left",
        size=(240, 240),
    )
    np.testing.assert_array_equal(frame, draw_arena(150, 150, task.frames[0], **kw))
    # ... not of the true distances (which differ in the faulty sensor only)
    true = s.sensors["ultrasonic"]
    assert abs(task.frames[0][3] - true[3]) > 1.0
    np.testing.assert_array_equal(task.frames[0][:3], true[:3])
    assert not np.array_equal(frame, draw_arena(150, 150, true, **kw))
    env.close()


def test_arena_render_over_the_serial_fake_equals_in_process():
    with FakeRover(SimRover()) as fake:
        local = make_arena(render_mode="rgb_array")
        remote = make_arena(robot=f"serial:{fake.port}", render_mode="rgb_array")
        local.reset(seed=5)
        remote.reset(seed=5)
        for a in (0, 2, 0, 0, 3):
            local.step(a)
            remote.step(a)
        np.testing.assert_array_equal(local.render(), remote.render())
        remote.close()
        local.close()


def test_point_frame_goal_radius_and_success_colour():
    c = Canvas(-1, 1, -1, 1, (300, 300))
    far = draw_point(np.array([-0.5, -0.5]), np.array([0.5, 0.5]), 0.1, size=(300, 300))
    assert colour_at(far, c, 0.5, 0.5) == GOAL  # the goal's centre dot
    assert colour_at(far, c, 0.5 + 0.1, 0.5) == GOAL  # the success circle at the threshold
    assert colour_at(far, c, 0.55, 0.45) == BG  # inside the (open) circle, off the grid lines
    assert colour_at(far, c, -0.5, -0.5) == ROBOT
    near = draw_point(np.array([0.55, 0.5]), np.array([0.5, 0.5]), 0.1, size=(300, 300))
    assert colour_at(near, c, 0.55, 0.5) == GOAL  # inside the radius: drawn as success


def test_point_env_render_modes():
    plain = make_point_reach()
    plain.reset(seed=0)
    assert plain.render() is None and plain._path == []
    with pytest.raises(ValueError, match="render_mode='human'"):
        make_point_reach(render_mode="human")
    # refused before the robot is opened: the bad argument is named, not the missing port
    with pytest.raises(ValueError, match="render_mode='human'"):
        make_arena(render_mode="human", robot="serial:/dev/teachbot-no-such-port")
    for bad in ((10, 320), (320,), "big", (np.nan, 3)):
        with pytest.raises(ValueError, match="render_size"):
            make_point_reach(render_mode="rgb_array", render_size=bad)
        with pytest.raises(ValueError, match="render_size"):
            make_nav_marker(render_mode="rgb_array", render_size=bad)
    env = make_point_reach(render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    for _ in range(4):
        obs, *_ = env.step(np.array([0.5, -0.5]))
    assert len(env._path) == 5
    c = Canvas(-1, 1, -1, 1, (320, 320))
    assert colour_at(env.render(), c, *obs["achieved_goal"]) in (ROBOT, GOAL)


def test_nav_frame_is_the_room_and_the_decoded_sonar_percept():
    env = make_nav_marker(obstacles=1, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()
    obs, _ = env.reset(seed=2)
    for _ in range(3):
        obs, *_ = env.step(3)
    b, p = env.batch, env.batch.p
    frame = env.render()
    assert frame.shape == (300, 360, 3) and len(env._path) == 4
    # the sonars drawn are the percept decoded back to metres (s = log(d/min) / log(max/min))
    sonar = p.sonar_min * (p.sonar_max / p.sonar_min) ** obs[:24].astype(float)
    from teachbot.envs.nav.geometry import raycast

    true = raycast(b.pose[:, :2], b.pose[:, 2:3] + b.sonar_rel[None], b.segments(), p.sonar_max)[0]
    assert np.median(np.abs(sonar / true - 1)) < 0.1  # decoding is right: within the sonar noise
    kw = dict(path=env._path, marker_seen=bool(b.visible()[0]), size=(300, 360))
    args = (b.room.width, b.room.depth, b.room.furniture, b.obstacles[0], b.marker[0], b.pose[0])
    cap = f"step 3  marker {'in view' if kw['marker_seen'] else 'lost'}"
    np.testing.assert_array_equal(
        frame, draw_nav(*args, sonar, p.success_radius, p.radius, caption=cap, **kw)
    )
    c = Canvas(0, b.room.width, 0, b.room.depth, (300, 360))
    x, y, th = b.pose[0]
    behind = (x - 0.15 * math.cos(th), y - 0.15 * math.sin(th))
    assert colour_at(frame, c, *behind) == ROBOT
    mx, my = b.marker[0][:2]
    inward = (mx + 0.01 * b.marker[0][2], my + 0.01 * b.marker[0][3])  # the marker's bar on its wall
    assert colour_at(frame, c, *inward) == GOAL
    with pytest.raises(ValueError, match="render_mode='human'"):
        make_nav_marker(render_mode="human")


@pytest.mark.parametrize("name", ["arena", "point-reach", "nav-marker"])
def test_record_episodes_writes_a_filmstrip(name, tmp_path):
    from teachbot.video import record_episodes

    class Policy:
        def __init__(self, space):
            self.space = space

        def act(self, obs, explore=False):
            return self.space.sample()

    env = {"arena": make_arena, "point-reach": make_point_reach, "nav-marker": make_nav_marker}[name]()
    space = env.action_space
    space.seed(0)
    env.close()
    made = record_episodes(name, {"max_episode_steps": 6}, Policy(space), 1, 0, tmp_path, "ep")
    assert len(made) == 1
    assert (tmp_path / "ep_ep0_filmstrip.png").stat().st_size > 1000


def test_filmstrip_clock_uses_the_robots_step_time(tmp_path, monkeypatch):
    # nav-marker videos play 2 actions a second, but an action is 3 s of robot time: the
    # filmstrip labels frame i with i * step_s when the env's metadata gives step_s
    import matplotlib.axes

    from teachbot.video import write_filmstrip

    titles: list[str] = []
    orig = matplotlib.axes.Axes.set_title
    monkeypatch.setattr(
        matplotlib.axes.Axes, "set_title", lambda self, t, *a, **k: titles.append(t) or orig(self, t, *a, **k)
    )
    frames = np.zeros((5, 40, 40, 3), np.uint8)
    write_filmstrip(tmp_path / "a.png", frames, n=5, fps=2, step_s=3.0)
    assert titles == ["t = 0.00 s", "t = 3.00 s", "t = 6.00 s", "t = 9.00 s", "t = 12.00 s"]
    titles.clear()
    write_filmstrip(tmp_path / "b.png", frames, n=5, fps=2)
    assert titles == ["t = 0.00 s", "t = 0.50 s", "t = 1.00 s", "t = 1.50 s", "t = 2.00 s"]
    assert make_nav_marker().metadata["step_s"] == 3.0
