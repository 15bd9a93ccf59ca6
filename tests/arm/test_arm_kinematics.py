"""FK against hand-computed poses and MuJoCo's site/body positions; IK round trips and workspace."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teachbot.envs.arm.reach import sample_goal_params
from teachbot.robots.arm.kinematics import fk, fk_points, ik, ik_candidates, reachable
from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW, load_model


@pytest.mark.parametrize(
    "q, expected",
    [
        # all zeros: upper arm up (0.024, 0.128), forearm + tool forward (0.124 + 0.126)
        ((0, 0, 0, 0), (0.012 + 0.024 + 0.124 + 0.126, 0.0, 0.036 + 0.0595 + 0.128)),
        # yaw 90 deg: the same pose turned onto the +y axis (joint-1 axis at x = 0.012)
        ((np.pi / 2, 0, 0, 0), (0.012, 0.274, 0.2235)),
        # wrist pitched down 90 deg: the tool hangs 0.126 below joint 4
        ((0, 0, 0, np.pi / 2), (0.012 + 0.024 + 0.124, 0.0, 0.2235 - 0.126)),
        # shoulder tilted forward 90 deg: link 2 lies along +x (0.128), its 0.024 offset points down
        ((0, np.pi / 2, 0, 0), (0.012 + 0.128, 0.0, 0.0955 - 0.024 - 0.124 - 0.126)),
    ],
)
def test_fk_hand_computed(q, expected):
    np.testing.assert_allclose(fk(np.array(q, float)), expected, atol=1e-12)


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(JOINT_LOW, JOINT_HIGH, (n, 4))


def test_fk_matches_mujoco_site_and_bodies(rng):
    m = load_model()
    d = mujoco.MjData(m)
    qs = _random_q(rng, 200)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("link2", "link3", "link4")]
    for q in qs:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(fk(q), d.site("tool").xpos, atol=1e-12)
        np.testing.assert_allclose(fk_points(q)[:3], d.xpos[ids], atol=1e-12)
    # batched call gives the same as one at a time
    np.testing.assert_allclose(
        fk(qs.reshape(20, 10, 4)).reshape(200, 3), np.stack([fk(q) for q in qs]), atol=0
    )


def test_ik_round_trip_is_exact_and_within_limits(rng):
    qs = _random_q(rng, 500)
    pts = fk_points(qs)
    qs = qs[(pts[:, 1:, 2] > 0.01).all(axis=1)]  # joints 3, 4 and the tool above the table
    p = fk(qs)
    q_ik, ok = ik(p)
    assert ok.mean() > 0.99  # every such p is reachable by construction; only the pitch grid can miss
    np.testing.assert_allclose(fk(q_ik[ok]), p[ok], atol=1e-12)
    assert np.all(q_ik[ok] >= JOINT_LOW - 1e-9) and np.all(q_ik[ok] <= JOINT_HIGH + 1e-9)


def test_ik_prefers_the_reference_configuration(rng):
    qs = _random_q(rng, 100)
    pts = fk_points(qs)
    qs = qs[(pts[:, 1:, 2] > 0.01).all(axis=1)]
    q_ik, ok = ik(fk(qs), q_ref=qs, n_pitch=360)
    assert ok.all()
    # the true configuration is one solution; the nearest grid solution differs by < 1 grid step in
    # tool pitch (1 deg), which moves the other joints by a few degrees -- unless that neighbour is
    # out of the joint ranges (q near a limit), where another branch can win
    near = np.max(np.abs(q_ik - qs), axis=1) < 0.1
    assert near.mean() > 0.9


def test_ik_single_point_and_unreachable():
    q, ok = ik(fk(HOME), q_ref=HOME)
    assert ok and q.shape == (4,)
    np.testing.assert_allclose(fk(q), fk(HOME), atol=1e-12)
    q_bad, ok_bad = ik(np.array([[0.6, 0.0, 0.1], [0.2, 0.0, -0.05], [0.0, 0.0, 0.5]]))
    assert not ok_bad.any() and np.isnan(q_bad).all()  # too far, under the table, above reach (0.38 m)


def test_ik_candidates_all_reach_the_target():
    cand = ik_candidates(np.array([[0.2, 0.05, 0.15]]), n_pitch=36)
    assert cand.shape == (1, 2, 2, 36, 4)
    good = np.isfinite(cand).all(-1)
    assert good.sum() > 10
    np.testing.assert_allclose(
        fk(cand[good]), np.broadcast_to([0.2, 0.05, 0.15], (good.sum(), 3)), atol=1e-12
    )


def test_eq_4_1_workspace_is_reachable(rng):
    g = sample_goal_params("sphere", rng, 3000)
    # Eq. 4.1 lies inside the arm's reach except a sliver right above the base axis (~5e-5 of it)
    assert reachable(g).mean() > 0.998
