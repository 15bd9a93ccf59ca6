"""One learner on ``arm-reach-image`` with the CPU-sized settings of the perception runs: what the
``perception-arm`` experiment and the teach pipeline (:mod:`teachbot.pipelines.teach`) share."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: CPU-sized PETS: the PETS paper's reacher settings (population 400 x 20 particles x horizon 25 x 5 CEM
#: iterations, 4 x 200 hidden) cost ~300 GFLOP per env step (multiply-add = 2); these ~0.7 GFLOP.
PETS_CPU = {
    "hidden": 64,
    "layers": 3,
    "population": 100,
    "elites": 10,
    "particles": 5,
    "horizon": 15,
    "iterations": 3,
    "max_epochs": 100,
    "max_train_steps": 2000,
    "threads": 1,
}
#: ``pets-head``: the CPU planner above, the ensemble on the 8 joint values only
#: (joint 1 not a dynamics input: ``state_frame=arm_yaw``) and the cost ||head(q) - y(x_goal)|| of a
#: head from the 4 joint angles to the image embedding, refitted after every episode
#: (:mod:`teachbot.agents.pets.latent_head`).
PETS_HEAD_CPU = {**PETS_CPU, "state_frame": "arm_yaw", "head_inputs": 4}
#: DDPG: rewards are in [-4, 0] per step (not Fetch's {-1, 0}), so no target clipping to [-1/(1-gamma), 0].
#: action_l2 0.1 (Fetch's 1.0 is sized for rewards of -1 per step; near the goal the latent reward is
#: ~0.2 per step, and holding the arm against gravity needs a steady small action)
DDPG_CPU = {"clip_target": "false", "hidden": "(128,128)", "threads": 1, "action_l2": 0.1}


#: The latent reward of the perception-arm runs (the squared reward is flat at the goal).
REWARD = "distance"


def agent_overrides(agent: str) -> dict[str, Any]:
    presets: dict[str, dict[str, Any]] = {"pets": PETS_CPU, "pets-head": PETS_HEAD_CPU}
    src = presets.get(agent, DDPG_CPU)
    return {f"agent.{k}": v for k, v in src.items()}


def train_one(
    agent: str,
    out: Path,
    seed: int,
    env_kwargs: dict[str, Any],
    steps: int,
    eval_every: int,
    eval_episodes: int,
    learning_starts: int,
    extra: dict[str, Any] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Train one agent (``progress``: the trainer's progress bar); returns the episode/eval CSV rows and (still open) ``env``, ``eval_env``
    and ``agent`` when ``extra`` is given (the caller closes them), else closes the envs.
    ``extra``: more Trainer overrides (``agent.KEY`` for the agent), applied last."""
    from teachbot.train import Trainer

    ov: dict[str, Any] = {
        "steps": steps,
        "seed": seed,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "learning_starts": learning_starts,
        "progress": progress,
        "checkpoint_every": steps,
        "save_buffer": False,
        **agent_overrides(agent),
    }
    if agent == "ddpg":
        ov.update({"batch_size": 128, "train_every": 1, "gradient_steps": 1, "her_strategy": "future"})
    ov.update(extra or {})
    trainer = Trainer("arm-reach-image", agent, out, ov, env_kwargs)
    assert trainer.eval_env is not None  # a Trainer built from names makes both envs
    task = getattr(trainer.eval_env.unwrapped, "task", None)
    if task is not None and float(getattr(task, "explore", 0.0)) > 0:
        task.explore = 0.0  # evaluations aim at the goal the image shows, never a looked-around one
    trainer.train()
    eps, evs = trainer.run.csv("episodes").rows(), trainer.run.csv("eval").rows()
    if extra is None:
        trainer.env.close()
        trainer.eval_env.close()
        return {"episodes": eps, "evals": evs}
    return {
        "episodes": eps,
        "evals": evs,
        "env": trainer.env,
        "eval_env": trainer.eval_env,
        "agent": trainer.agent,
    }


def column(rows: list[dict[str, str]], key: str) -> list[float]:
    """One CSV column as floats (an empty cell: NaN)."""
    return [float(r[key]) if r.get(key, "") not in ("", None) else float("nan") for r in rows]
