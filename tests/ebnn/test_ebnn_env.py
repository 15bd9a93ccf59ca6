"""nav-marker: env contract, seeded determinism, percept semantics, the avoidance routine, batch == single."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from teachbot.envs.nav.marker import NavMarkerEnv
from teachbot.envs.nav.world import N_CAMERA, N_LASER, N_SONAR, TURN_DEG, NavBatch, hash_normal
from teachbot.registry import make_env
from teachbot.safety import InvalidActionError


def test_env_checker_and_registry():
    env = make_env("nav-marker")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (46,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.action_space.n == 7


def test_seeded_determinism_and_seed_matters():
    a, b = NavMarkerEnv(obstacles=1), NavMarkerEnv(obstacles=1)
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa, ob)
    for act in [3, 2, 4, 3, 0, 6, 3, 3]:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4] and np.isfinite(ra[0]).all()
        if ra[2] or ra[3]:
            break
    oc, _ = a.reset(seed=12)
    assert not np.array_equal(oc, oa)


def test_invalid_actions_are_refused():
    env = NavMarkerEnv()
    env.reset(seed=0)
    for bad in (7, -1, 2.5, np.nan, "left", [0, 1]):
        with pytest.raises(InvalidActionError):
            env.step(bad)


def test_vectorised_batch_equals_single_envs():
    seeds = [3, 4, 5, 6, 7]
    singles = [NavMarkerEnv(marker="moving", obstacles=1) for _ in seeds]
    obs_single = [e.reset(seed=s)[0] for e, s in zip(singles, seeds)]
    # the single env seeds its robot from gymnasium's np_random (PCG64(SeedSequence(seed)))
    subs = [int(np.random.default_rng(s).integers(0, 2**63)) for s in seeds]
    batch = NavBatch(len(seeds), marker="moving", obstacles=1)
    obs_b = batch.reset(seeds=subs)
    np.testing.assert_array_equal(obs_b, np.stack(obs_single))
    rng = np.random.default_rng(0)
    live = np.ones(len(seeds), bool)
    for _ in range(25):
        act = rng.integers(0, 7, len(seeds))
        ob, r, term, trunc, info = batch.step(act)
        for i, e in enumerate(singles):
            if not live[i]:
                continue
            o1, r1, t1, tr1, inf1 = e.step(int(act[i]))
            np.testing.assert_array_equal(ob[i], o1)
            assert (r[i], term[i], trunc[i]) == (r1, t1, tr1)
            live[i] = not (t1 or tr1)
        if not live.any():
            break


def test_percepts_mean_what_the_paper_says():
    b = NavBatch(1)
    b.reset(seeds=[0])
    mx, my = b.marker[0, :2]
    # robot 4 m in front of the marker, facing it: marker straight ahead
    b.pose[0] = (mx, my - 4.0, np.pi / 2)
    o = b.observe()[0]
    sonar, laser, cam = o[:N_SONAR], o[N_SONAR : N_SONAR + N_LASER], o[N_SONAR + N_LASER :]
    assert cam.shape == (N_CAMERA,) and cam[5:7].min() > 0.9 * cam.max()  # the centre bins fire
    # laser: the wall 4 m ahead, accurate: 4 m / 4 m range (minus a little averaging)
    assert 0.97 < laser.mean() <= 1.0
    # sonar 0 points ahead (4 m wall), log scale: log(4/0.15)/log(6/0.15) = 0.89 (± noise)
    assert abs(sonar[0] - np.log(4 / 0.15) / np.log(6 / 0.15)) < 0.05
    # turn the robot 40 deg left: the marker moves to the right half of the image
    b.pose[0, 2] += np.deg2rad(40)
    cam = b.observe()[0, N_SONAR + N_LASER :]
    assert np.argmax(cam) < 5
    # face away: the marker is out of view, the camera reads all zeros
    b.pose[0, 2] = -np.pi / 2
    assert np.all(b.observe()[0, N_SONAR + N_LASER :] == 0)


def _min_wall_distance(batch: NavBatch) -> np.ndarray:
    segs = batch.segments()
    p = batch.pose[:, None, :2]
    a, e = segs[..., :2], segs[..., 2:] - segs[..., :2]
    u = np.clip(((p - a) * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(a + u[..., None] * e - p, axis=-1).min(-1)


def test_avoidance_keeps_the_robot_off_walls_whatever_the_command():
    b = NavBatch(64, marker="moving", obstacles=2)
    b.reset(seeds=list(range(64)))
    worst = np.inf
    for t in range(60):
        act = np.full(64, 3) if t % 2 else np.random.default_rng(t).integers(0, 7, 64)  # straight into walls
        _, _, term, trunc, _ = b.step(act)
        worst = min(worst, _min_wall_distance(b).min())
        if (term | trunc).any():
            b.reset(mask=term | trunc)
    assert worst > b.p.radius  # never touches a wall, furniture or obstacle


def test_rewards_and_termination():
    b = NavBatch(200)
    b.reset(seeds=list(range(200)))
    done = np.zeros(200, bool)
    succ = np.zeros(200, bool)
    for _ in range(25):  # a controller that steers at the marker (it sees the true bearing)
        br, _, _ = b.bearing()
        act = np.argmin(np.abs(np.deg2rad(TURN_DEG)[None] - 0.8 * br[:, None]), 1)
        _, r, term, trunc, info = b.step(act)
        assert np.all(r[term & info["is_success"]] == 100) and np.all(r[term & info["lost"]] == -100)
        assert np.all(r[~term] == 0)
        succ |= ~done & info["is_success"]
        done |= term | trunc
    assert succ.mean() > 0.95  # steering at the marker solves the obstacle-free task


def test_hash_noise_is_standard_normal_and_deterministic():
    key = np.arange(2000, dtype=np.uint64)
    z = hash_normal(key, np.zeros(2000, np.int64), 34)
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1) < 0.02
    np.testing.assert_array_equal(z, hash_normal(key, np.zeros(2000, np.int64), 34))
    assert not np.array_equal(z, hash_normal(key, np.ones(2000, np.int64), 34))


def test_bearing_steering_reference_gets_round_obstacles():
    # the simulator's validity check (issue 13): a controller that steers at the true bearing must
    # reach the marker in >= 90 % of episodes with an obstacle on the path (measured: 98.75 % of 400
    # in room A with the 0.9 m passage, 94 % before it); before the swept-path avoidance it
    # dead-locked in 83 % of them
    from teachbot.agents.ebnn.analysis import greedy_outcomes, steer_policy

    res = greedy_outcomes(lambda obs, b: steer_policy(b), NavBatch(200, obstacles=1), list(range(200)))
    assert res["success"] >= 0.9, res["success"]
    assert res["cut"] < 0.02  # no dead-locks against the avoidance routine


def test_commanded_turn_is_never_undone_at_a_box_corner():
    # the dead-lock found in issue 13: disc 0.03 m from a box corner, commanded turn towards it;
    # the old routine undid the turn and refused the move, so the robot froze for 20 actions
    b = NavBatch(1, obstacles=1)
    b.reset(seeds=[0])
    b.obstacles[0, 0] = (6.11, 3.98, 7.09, 4.97)
    b.pose[0] = (6.09, 3.65, 2.03)
    start = b.pose[0].copy()
    b.step(np.array([5]))  # -30 deg
    assert abs(b.pose[0, 2] - start[2]) > np.deg2rad(5) or np.hypot(*(b.pose[0, :2] - start[:2])) > 0.1
    assert _min_wall_distance(b)[0] > b.p.radius


def test_marker_places_are_validated_and_used():
    b = NavBatch(3, marker="fixed", marker_index=4)
    b.reset(seeds=[0, 1, 2])
    np.testing.assert_array_equal(b.marker[:, :2], np.tile(b.room.markers[4][:2], (3, 1)))
    m = NavBatch(50, marker="moving", marker_choices=(0, 1))
    m.reset(seeds=list(range(50)))
    places = {tuple(x) for x in m.marker[:, :2].tolist()}
    assert places == {tuple(m.room.markers[k][:2]) for k in (0, 1)}
    with pytest.raises(ValueError, match="marker_index=9"):
        NavBatch(1, marker_index=9)


def test_start_bearing_option_widens_the_starts_and_is_validated():
    default = NavBatch(300)
    default.reset(seeds=list(range(300)))
    wide = NavBatch(300, start_bearing=80.0)
    wide.reset(seeds=list(range(300)))
    b0, b1 = (np.rad2deg(np.abs(x.bearing()[0])) for x in (default, wide))
    # uniform heading offsets: within +-30 deg by default (NavParams), up to +-80 deg with the option
    assert b0.max() <= 30.0 + 1e-9 and b1.max() <= 80.0 + 1e-9 and b1.max() > 60.0
    assert wide.visible().all()  # the marker is in view at every start
    with pytest.raises(ValueError, match="start_bearing=95"):
        NavBatch(1, start_bearing=95.0)


def test_occluding_obstacles_hide_the_marker_only_on_the_line_of_sight():
    b = NavBatch(1, obstacles=1, occlusion=True)
    b.reset(seeds=[0])
    mx, my = b.marker[0, :2]
    b.pose[0] = (mx, my - 4.0, np.pi / 2)  # 4 m in front of the marker, facing it (a vertical sight line)
    cam = slice(N_SONAR + N_LASER, None)
    b.obstacles[0, 0] = (mx - 0.5, my - 2.5, mx + 0.5, my - 1.5)  # a box 1.5-2.5 m ahead, on the line
    assert b.occluded()[0] and np.all(b.observe()[0, cam] == 0)
    seen_over = NavBatch(1, obstacles=1)  # the default: the marker hangs above the boxes
    seen_over.reset(seeds=[0])
    seen_over.pose[0], seen_over.obstacles[0, 0] = b.pose[0], b.obstacles[0, 0]
    assert seen_over.observe()[0, cam].max() > 0.5
    b.obstacles[0, 0] = (mx + 0.6, my - 2.5, mx + 1.6, my - 1.5)  # beside the line: the marker is seen
    assert not b.occluded()[0] and b.observe()[0, cam].max() > 0.5
    b.obstacles[0, 0] = (mx - 0.5, my - 6.0, mx + 0.5, my - 5.0)  # behind the robot: seen
    assert not b.occluded()[0]
    # a diagonal sight line that passes the box's corner by 0.1 m, then one that cuts it
    b.pose[0] = (mx - 3.0, my - 3.0, np.pi / 4)
    b.obstacles[0, 0] = (mx - 1.9, my - 1.0, mx - 1.5, my - 0.6)
    assert not b.occluded()[0]
    b.obstacles[0, 0] = (mx - 1.7, my - 1.7, mx - 1.3, my - 1.3)
    assert b.occluded()[0]
    # losing the marker behind a box does not end the episode: only leaving the pan range does
    b.pose[0] = (mx, my - 4.0, np.pi / 2)
    b.obstacles[0, 0] = (mx - 0.5, my - 2.5, mx + 0.5, my - 1.5)
    assert b.visible()[0]


def test_obstacle_size_is_used_validated_and_every_one_obstacle_start_has_its_box():
    for size in ((0.8, 1.1), (1.2, 1.5)):
        b = NavBatch(400, obstacles=1, obstacle_size=size)
        b.reset(seeds=list(range(400)))
        side = b.obstacles[:, 0, 2] - b.obstacles[:, 0, 0]
        assert (b.obstacles[:, 0, 0] != -10.0).all()  # placed at every start (earlier: 4 % had none)
        assert side.min() >= size[0] - 1e-9 and side.max() <= size[1] + 1e-9
        np.testing.assert_allclose(side, b.obstacles[:, 0, 3] - b.obstacles[:, 0, 1])  # squares
        # a passage wider than the robot (0.6 m) between every box and the walls: no sealed corridor
        x0, y0, x1, y1 = b.obstacles[:, 0].T
        gap = np.minimum.reduce([x0, y0, b.room.width - x1, b.room.depth - y1])
        assert gap.min() >= b.p.obstacle_passage - 1e-9 and b.p.obstacle_passage > 2 * b.p.radius
    with pytest.raises(ValueError, match=r"obstacle_size=\(1.5, 1.0\)"):
        NavBatch(1, obstacle_size=(1.5, 1.0))
    with pytest.raises(ValueError, match="obstacle_passage=-1"):
        NavBatch(1, obstacle_passage=-1.0)
    env = NavMarkerEnv(obstacles=1, obstacle_size=(1.2, 1.3), occlusion=True)
    env.reset(seed=3)
    assert env.batch.p.occlusion and 1.2 <= env.batch.obstacles[0, 0, 2] - env.batch.obstacles[0, 0, 0] <= 1.3


def test_camera_steering_reference_reads_only_the_camera():
    from teachbot.agents.ebnn.analysis import camera_steer_policy

    b = NavBatch(1)
    b.reset(seeds=[0])
    mx, my = b.marker[0, :2]
    b.pose[0] = (mx, my - 4.0, np.pi / 2)
    straight = int(np.flatnonzero(TURN_DEG == 0.0)[0])
    assert camera_steer_policy(b.observe(), b)[0] == straight  # marker dead ahead
    b.pose[0, 2] = np.pi / 2 - np.deg2rad(60)  # marker 60 deg to the left: 0.8 x 60 = 48 -> sharp left
    assert TURN_DEG[camera_steer_policy(b.observe(), b)[0]] == 60.0
    blank = b.observe()
    blank[:, N_SONAR + N_LASER :] = 0.0  # nothing seen: straight on
    assert camera_steer_policy(blank, b)[0] == straight
