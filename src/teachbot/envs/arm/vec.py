"""``ArmReachVec``: many ``arm-reach`` envs stepped as one batch (a ``gymnasium.vector.VectorEnv``).

Same semantics as N copies of ``make_env("arm-reach", ...)`` seeded ``seed, seed + 1, ...`` (the
``SyncVectorEnv`` convention) with next-step autoreset: the step after an episode ends resets that
env and ignores its action (reward 0, not terminated/truncated). The hot path has no Python loop
over envs: batched numpy (action validation, the safety filter on (N, 4) limits, rewards, FK of
the tool) around one ``mujoco.rollout`` call that steps all N states ``n_substeps`` in C on one
cache-hot MjData. The model's solver warm start is off, so this is bit-identical to stepping each
env's own MjData (tested). Resets reuse the single env's task and driver code, so goals and
randomised dynamics are drawn exactly as there; delayed and noisy arms use their drivers' seeded
delay queues and noise streams. The drivers' MjData hold only the reset states (no rendering).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco import rollout

from teachbot.envs.arm.reach import ACTION_SCALE, ArmReachTask, goal_distance
from teachbot.robots.arm.dynamics import DynamicsRanges
from teachbot.robots.arm.kinematics import fk
from teachbot.robots.arm.limits import EFFORT_LIMIT
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW, N_SUBSTEPS
from teachbot.robots.arm.sim import SimArm, real_arm
from teachbot.safety import SafetyLayer, SafetyLimits, validate_action


class ArmReachVec(VectorEnv):
    """``num_envs`` arm reachers; kwargs as ``make_env("arm-reach")`` plus ``real_seed`` (all envs on
    the perturbed "real" arm of ``arm-reach-real``)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 64,
        goal_mode: str = "sphere",
        max_episode_steps: int = 50,
        action_scale: float = ACTION_SCALE,
        distance_threshold: float = 0.04,
        fixed_goal: Any = None,
        start: Any = None,
        dynamics_randomization: bool = False,
        n_substeps: int = N_SUBSTEPS,
        effort_limit: float | None = EFFORT_LIMIT,
        real_seed: int | None = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs}: must be >= 1")
        self.num_envs = n = int(num_envs)
        ranges = DynamicsRanges() if dynamics_randomization else None
        if real_seed is not None:
            self.robots = [real_arm(real_seed) for _ in range(n)]
            real = self.robots[0].dynamics
        else:
            real = None
            self.robots = [SimArm(randomize=ranges, n_substeps=n_substeps) for _ in range(n)]
        self.tasks = [
            ArmReachTask(goal_mode, action_scale, distance_threshold, fixed_goal, start) for _ in range(n)
        ]
        self._noisy = ranges is not None or (
            real is not None and (real.obs_noise_pos > 0 or real.obs_noise_vel > 0)
        )
        self.single_observation_space = self.tasks[0].observation_space
        self.single_action_space = self.tasks[0].action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.action_scale = float(action_scale)
        self.distance_threshold = float(distance_threshold)
        self.max_episode_steps = int(max_episode_steps)
        self.effort_limit = None if effort_limit is None else float(effort_limit)
        tile = lambda v: np.tile(np.asarray(v, dtype=np.float64), (n, 1))  # noqa: E731
        self.safety = SafetyLayer(
            SafetyLimits(tile(JOINT_LOW), tile(JOINT_HIGH), tile(np.full(4, action_scale)))
        )
        self._rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self.q = np.zeros((n, 4))  # true joint angles (the tool is FK of these)
        self.q_obs = np.zeros((n, 4))  # readings (noisy on randomised / real arms)
        self.v_obs = np.zeros((n, 4))
        self.effort = np.zeros((n, 4))
        self.goals = np.zeros((n, 3))
        self.t = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._reset_called = False
        # rollout buffers: one shared model unless dynamics differ per env
        m0 = self.robots[0].model
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        nstate = mujoco.mj_stateSize(m0, self._spec)
        assert nstate == 1 + 4 + 4, f"unexpected state layout ({nstate}); expected time, qpos, qvel"
        self._models: Any = m0 if (ranges is None and real_seed is None) else [r.model for r in self.robots]
        self._rdata = mujoco.MjData(m0)
        self._nsub = self.robots[0].n_substeps
        self._state = np.zeros((n, nstate))
        self._out = np.zeros((n, self._nsub, nstate))
        self._sens = np.zeros((n, self._nsub, m0.nsensordata))
        self._delayed = [
            i for i, r in enumerate(self.robots) if r.dynamics.action_delay > 0 or ranges is not None
        ]

    # --- helpers --------------------------------------------------------------------------------
    def _reset_one(self, i: int, options: dict[str, Any] | None) -> None:
        robot = self.robots[i]
        state = self.tasks[i].reset(robot, self._rngs[i], options)
        mujoco.mj_getState(robot.model, robot.data, self._state[i], self._spec)
        self.q[i] = robot.data.qpos
        self.q_obs[i], self.v_obs[i], self.effort[i] = state.positions, state.velocities, state.efforts
        self.goals[i] = self.tasks[i].goal
        self.t[i] = 0

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([self.q_obs, self.v_obs], axis=1).astype(np.float32),
            "achieved_goal": fk(self.q).astype(np.float32),
            "desired_goal": self.goals.astype(np.float32),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        return -(goal_distance(achieved_goal, desired_goal) > self.distance_threshold).astype(np.float32)

    # --- VectorEnv ------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        n = self.num_envs
        seeds: list[int | None] = (
            [None] * n
            if seed is None
            else ([seed + i for i in range(n)] if isinstance(seed, int) else list(seed))
        )
        if len(seeds) != n:
            raise ValueError(f"{len(seeds)} seeds for {n} envs")
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(n, dtype=bool)), dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"reset_mask has shape {mask.shape}, expected ({n},)")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._reset_one(int(i), options)
        self._autoreset[mask] = False
        self._reset_called = True
        return self._obs(), {}

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._reset_called:
            raise RuntimeError("step() before reset()")
        a = validate_action(actions, self.action_space).astype(np.float64)
        safe = self.safety.filter(self.q_obs + self.action_scale * a, self.q_obs)
        resetting = self._autoreset.copy()
        ctrl = safe
        if self._delayed:
            ctrl = safe.copy()
            for i in self._delayed:
                if not resetting[i]:
                    ctrl[i] = self.robots[i].delayed(safe[i])
        rollout.rollout(
            self._models,
            self._rdata,
            self._state,
            ctrl[:, None, :],
            nstep=self._nsub,
            state=self._out,
            sensordata=self._sens,
        )
        self._state[:] = self._out[:, -1]
        self.q[:] = self._state[:, 1:5]
        self.effort[:] = self._sens[:, -1]
        if self._noisy:
            for i, robot in enumerate(self.robots):
                if not resetting[i]:
                    self.q_obs[i], self.v_obs[i] = robot.noisy(self.q[i].copy(), self._state[i, 5:9].copy())
        else:
            self.q_obs[:] = self.q
            self.v_obs[:] = self._state[:, 5:9]
        for j in np.flatnonzero(resetting):  # next-step autoreset: overwrite what was simulated
            self._reset_one(int(j), None)
        self.t[~resetting] += 1
        obs = self._obs()
        dist = goal_distance(fk(self.q), self.goals)  # float64, as the single env's MuJoCo tool site
        success = dist <= self.distance_threshold
        reward = np.where(success, 0.0, -1.0)
        terminated = np.zeros(self.num_envs, dtype=bool)
        if self.effort_limit is not None:
            bad = (~np.isfinite(self.effort) | (np.abs(self.effort) > self.effort_limit)).any(axis=1)
            terminated = bad & ~resetting
        truncated = (self.t >= self.max_episode_steps) & ~terminated & ~resetting
        reward[resetting] = 0.0
        self._autoreset = terminated | truncated
        ones = np.ones(self.num_envs, dtype=bool)
        info = {
            "is_success": success.astype(np.float64),
            "_is_success": ~resetting,
            "distance": dist,
            "_distance": ~resetting,
            "lockdown": terminated,
            "_lockdown": ones,
        }
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        for r in self.robots:
            r.close()


def make_arm_reach_vec(num_envs: int = 64, **kwargs: Any) -> ArmReachVec:
    """Factory mirroring ``make_env("arm-reach", **kwargs)`` for ``num_envs`` envs at once."""
    return ArmReachVec(num_envs, **kwargs)


__all__ = ["ArmReachVec", "make_arm_reach_vec"]
