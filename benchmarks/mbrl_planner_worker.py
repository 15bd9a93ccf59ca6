"""mbrl-lib (PyPI ``mbrl`` 0.2.0) planner timing worker; runs inside its own venv (/tmp/mbrl-venv).

Started by ``bench_pets_planner.py`` as a long-lived subprocess so the two planners can be timed
alternately in one run. Protocol (one JSON object per line on stdin / stdout):

    -> {"cmd": "time", "preset": {...}, "reps": 3, "threads": 1}
    <- {"ok": true, "seconds_per_action": [...], "load": [...]}

The model is mbrl-lib's own PETS model for the same shapes as the arm (11-d state: 8 joint
readings + 3-d tool position, 4-d action): ``GaussianMLP`` (4x200, SiLU, ensemble of 5, TS∞ =
``propagation_method="fixed_model"``) in a ``OneDTransitionRewardModel`` (delta targets,
normalised inputs), wrapped in a ``ModelEnv`` whose reward is minus the tool-to-goal distance,
planned by ``TrajectoryOptimizerAgent`` with ``CEMOptimizer`` (alpha 0.1 on the old statistics =
teachbot's 0.9 on the new ones, mean of the elites returned).
"""

from __future__ import annotations

import json
import os
import sys
import time

import gymnasium as gym
import mbrl.models
import mbrl.planning
import numpy as np
import omegaconf
import torch

S, A, GOAL = 11, 4, slice(8, 11)
# process CPU time on 1 thread (= compute time, robust to the shared machine's load); wall time when
# timing several threads (CPU time would add the threads up)
CLOCK = time.process_time if os.environ.get("PETS_BENCH_CLOCK", "cpu") == "cpu" else time.perf_counter


class _ShapeEnv(gym.Env):
    """Only the spaces: ModelEnv and complete_agent_cfg read them."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (S,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (A,), np.float32)


def build(preset: dict, seed: int = 0):
    torch.manual_seed(seed)
    goal = torch.tensor([0.17, 0.0, 0.17])
    net = mbrl.models.GaussianMLP(
        S + A,
        S,
        "cpu",
        num_layers=preset["layers"],
        ensemble_size=preset["ensemble"],
        hid_size=preset["hidden"],
        deterministic=False,
        propagation_method=preset.get("mbrl_propagation", "fixed_model"),
        activation_fn_cfg={"_target_": "torch.nn.SiLU"},
    )
    dyn = mbrl.models.OneDTransitionRewardModel(
        net, target_is_delta=True, normalize=True, learned_rewards=False
    )

    def reward_fn(actions: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return -torch.linalg.vector_norm(next_obs[..., GOAL] - goal, dim=-1, keepdim=True)

    def term_fn(actions: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(next_obs.shape[0], 1, dtype=torch.bool)

    env = _ShapeEnv()
    model_env = mbrl.models.ModelEnv(
        env, dyn, term_fn, reward_fn, generator=torch.Generator().manual_seed(seed)
    )
    cfg = omegaconf.OmegaConf.create(
        {
            "_target_": "mbrl.planning.TrajectoryOptimizerAgent",
            "action_lb": [-1.0] * A,
            "action_ub": [1.0] * A,
            "planning_horizon": preset["horizon"],
            "replan_freq": 1,
            "verbose": False,
            "optimizer_cfg": {
                "_target_": "mbrl.planning.CEMOptimizer",
                "num_iterations": preset["iterations"],
                "elite_ratio": preset["elites"] / preset["population"],
                "population_size": preset["population"],
                "alpha": 1.0 - preset["alpha"],
                "device": "cpu",
                "lower_bound": "???",
                "upper_bound": "???",
                "return_mean_elites": True,
                "clipped_normal": False,
            },
            "_recursive_": False,  # needed with hydra-core >= 1.1 (mbrl 0.2.0 was written for 1.0)
        }
    )
    return mbrl.planning.create_trajectory_optim_agent_for_model(
        model_env, cfg, num_particles=preset["particles"]
    )


def main() -> int:
    agents: dict[str, object] = {}
    obs = np.zeros(S, np.float32)
    obs[GOAL] = [0.28, 0.0, 0.2]
    for line in sys.stdin:
        req = json.loads(line)
        if req.get("cmd") == "quit":
            break
        try:
            torch.set_num_threads(int(req.get("threads", 1)))
            key = json.dumps(req["preset"], sort_keys=True)
            if key not in agents:
                agents[key] = build(req["preset"])
                agents[key].act(obs)  # warm-up (allocations, first-call overheads)
            agent = agents[key]
            times = []
            for _ in range(int(req.get("reps", 3))):
                t0 = CLOCK()
                agent.act(obs)
                times.append(CLOCK() - t0)
            out = {
                "ok": True,
                "seconds_per_action": times,
                "load": list(os.getloadavg()),
                "torch": torch.__version__,
                "mbrl": getattr(mbrl, "__version__", "?"),
            }
        except Exception as e:  # report, keep serving
            out = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
