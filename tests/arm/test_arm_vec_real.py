"""ArmReachVec == N single envs on the same actions; the "real" arm differs but is reproducible;
dynamics randomization re-draws per episode within its ranges."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot import make_env
from teachbot.envs.arm.vec import ArmReachVec
from teachbot.robots.arm.dynamics import DynamicsRanges
from teachbot.robots.arm.model import LINK_MASSES
from teachbot.safety import InvalidActionError


def _flat(o: dict, i: int | None = None) -> np.ndarray:
    return np.concatenate([np.asarray(v if i is None else v[i], np.float64).ravel() for v in o.values()])


@pytest.mark.parametrize("kwargs", [{}, {"dynamics_randomization": True}, {"real_seed": 3}])
def test_batched_equals_single_envs_on_the_same_actions(kwargs):
    n, seed = 3, 40
    vec = ArmReachVec(n, max_episode_steps=7, **kwargs)  # short episodes: autoresets happen
    if "real_seed" in kwargs:
        singles = [make_env("arm-reach-real", real_seed=3, max_episode_steps=7) for _ in range(n)]
    else:
        singles = [make_env("arm-reach", max_episode_steps=7, **kwargs) for _ in range(n)]
    ov, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(_flat(ov, i), _flat(env.reset(seed=seed + i)[0]))
    rng = np.random.default_rng(0)
    done = np.zeros(n, bool)
    autoresets = 0
    for t in range(20):
        a = rng.uniform(-1.3, 1.3, (n, 4)).astype(np.float32)
        ov, rv, tv, trv, info = vec.step(a)
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: this step resets env i and ignores its action
                o, r, te, tr = env.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(a[i])
                assert info["is_success"][i] == inf["is_success"]
                assert info["distance"][i] == pytest.approx(inf["distance"], abs=1e-12)
            np.testing.assert_array_equal(_flat(ov, i), _flat(o))
            assert (rv[i], tv[i], trv[i]) == (r, te, tr), (t, i)
        autoresets += int(done.sum())
        done = tv | trv
    assert autoresets == 2 * n  # episodes of 7 steps: resets at steps 8 and 16 (1-based)


def test_vec_spaces_reward_and_errors():
    vec = ArmReachVec(5)
    assert vec.action_space.shape == (5, 4) and vec.single_action_space.shape == (4,)
    obs, _ = vec.reset(seed=0)
    assert obs["observation"].shape == (5, 8) and obs["desired_goal"].shape == (5, 3)
    assert vec.observation_space.contains(obs)
    ach = np.zeros((5, 3))
    des = np.array([[0, 0, 0.03], [0, 0, 0.05], [0.04, 0, 0], [0.1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(vec.compute_reward(ach, des, {}), [0, -1, 0, -1, 0])
    bad = np.zeros((5, 4), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(InvalidActionError, match="NaN"):
        vec.step(bad)
    with pytest.raises(InvalidActionError, match="shape"):
        vec.step(np.zeros((4, 4), np.float32))


def test_real_arm_differs_from_sim_but_is_reproducible():
    def run(name: str, **kw) -> np.ndarray:
        env = make_env(name, **kw)
        env.reset(seed=5, options={"goal": [0.17, 0.0, 0.17]})
        rng = np.random.default_rng(1)
        return np.array([_flat(env.step(rng.uniform(-1, 1, 4).astype(np.float32))[0]) for _ in range(20)])

    sim, real_a, real_b, real_other = (
        run("arm-reach"),
        run("arm-reach-real"),
        run("arm-reach-real"),
        run("arm-reach-real", real_seed=1),
    )
    np.testing.assert_array_equal(real_a, real_b)
    tool_gap = np.linalg.norm(sim[:, 8:11] - real_a[:, 8:11], axis=1)
    assert tool_gap.max() > 0.005  # delay + dynamics: the same actions end up millimetres to cm apart
    assert not np.allclose(real_a, real_other)
    dyn = make_env("arm-reach-real").unwrapped.robot.dynamics
    assert dyn.action_delay == 1 and dyn.obs_noise_pos > 0
    assert all(0.8 <= s <= 1.2 for s in dyn.mass_scale) and any(abs(s - 1) > 0.02 for s in dyn.mass_scale)


def test_dynamics_randomization_redraws_each_episode_within_ranges():
    env = make_env("arm-reach", dynamics_randomization=True)
    robot = env.unwrapped.robot
    ids = robot.nominal.body_ids
    masses = []
    for s in range(6):
        env.reset(seed=s)
        masses.append(robot.model.body_mass[ids].copy())
    masses = np.array(masses)
    lo, hi = DynamicsRanges().mass
    assert np.all(masses >= lo * np.array(LINK_MASSES) - 1e-12) and np.all(
        masses <= hi * np.array(LINK_MASSES) + 1e-12
    )
    assert len({tuple(m) for m in masses}) == 6  # a new draw every episode
    env.reset(seed=0)
    np.testing.assert_array_equal(robot.model.body_mass[ids], masses[0])  # seeded
    plain = make_env("arm-reach").unwrapped.robot
    np.testing.assert_array_equal(plain.model.body_mass[ids], LINK_MASSES)  # off by default


def test_sim_arm_state_snapshot_restores_the_trajectory():
    from teachbot.robots.arm.sim import SimArm

    arm = SimArm()
    arm.reset()
    arm.command(arm.read().positions + 0.1)
    snap = arm.get_state()
    ctrl = arm.data.ctrl.copy()
    arm.command(ctrl)
    after = arm.read().positions
    arm.set_state(snap)
    arm.command(ctrl)
    np.testing.assert_array_equal(arm.read().positions, after)  # deterministic from the snapshot
