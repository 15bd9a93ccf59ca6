"""``teachbot eval``: evaluate a run's checkpoint, print and save figures."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.agents.base import build_agent
from teachbot.io import atomic_write_json, load_torch
from teachbot.registry import make_env
from teachbot.rundir import RunDir
from teachbot.train import coerce_env_kwargs, evaluate


def load_agent(run_dir: str | Path, observation_space: Any = None, action_space: Any = None) -> Any:
    """Rebuild a run's agent from config.json and load its checkpoint (weights only)."""
    run = RunDir(run_dir, create=False)
    cfg = run.read_config()
    if observation_space is None:
        env = make_env(cfg["env"], **cfg["env_kwargs"])
        observation_space, action_space = env.observation_space, env.action_space
        env.close()
    agent = build_agent(
        cfg["agent"], observation_space, action_space, cfg["agent_overrides"], cfg["trainer"]["seed"]
    )
    agent.load_state_dict(load_torch(run.checkpoint_path)["agent"])
    return agent


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 20,
    env: str | None = None,
    seed: int = 12345,
    env_overrides: dict[str, str] | None = None,
) -> dict[str, Any]:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    run = RunDir(run_dir, create=False)
    cfg = run.read_config()
    env_name = env or cfg["env"]
    kwargs = dict(cfg["env_kwargs"]) if env is None else {}
    kwargs.update(coerce_env_kwargs(env_name, env_overrides or {}))
    e = make_env(env_name, **kwargs)
    agent = load_agent(run_dir, e.observation_space, e.action_space)
    res = evaluate(e, agent, episodes, seed)
    e.close()
    res.update({"env": env_name, "episodes": episodes, "seed": seed})
    stamp = time.strftime("%Y%m%d-%H%M%S")
    atomic_write_json(run.path / f"eval_{env_name.replace('/', '_')}_{stamp}.json", res)
    fig, ax = plt.subplots(1, 2 if "final_distances" in res else 1, figsize=(9, 3.4), squeeze=False)
    ax[0, 0].hist(res["returns"], bins=min(20, episodes))
    ax[0, 0].set(
        xlabel="episode return", ylabel="episodes", title=f"{env_name}: success {res['success_rate']:.2f}"
    )
    if "final_distances" in res:
        ax[0, 1].hist(np.asarray(res["final_distances"]) * 100, bins=min(20, episodes))
        ax[0, 1].set(xlabel="final distance to goal [cm]", title="final error")
    savefig(fig, run.plots / f"eval_{env_name.replace('/', '_')}_{stamp}.png")
    return res
