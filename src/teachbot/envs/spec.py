"""Env construction for a robot spec: which env a trained policy runs in on a robot, and which of
its training env's settings carry over (``teachbot deploy`` and ``teachbot eval --robot``)."""

from __future__ import annotations

from typing import Any

#: keys that pick the robot, not the task: never carried from the training env to the robot
ROBOT_KEYS = ("robot", "url", "token", "real", "real_seed", "jump_reset", "move_ticks")
#: an arm reacher run deployed on a REST arm uses the REST env (watchdog, stop on every failure)
REST_VARIANT = {"arm-reach": "arm-reach-rest", "arm-reach-real": "arm-reach-rest"}


def is_rest_spec(robot: str) -> bool:
    """Whether the robot spec names a REST arm (a URL, ``rest:URL``, or the in-process fake)."""
    return robot in ("fake", "fake-real") or robot.startswith(("rest:", "http://", "https://"))


def deploy_env(run_env: str | None, robot: str, env: str | None = None) -> str:
    """The env a deployment runs: ``--env``, else the run's env (``arm-reach-rest`` for ``ik``),
    switched to its REST variant when the robot is a REST arm."""
    name = env or run_env or "arm-reach-rest"
    return REST_VARIANT.get(name, name) if is_rest_spec(robot) else name


#: the arm reacher's task settings (its other kwargs configure the sim arm: not carried to a robot)
ARM_TASK_KEYS = (
    "goal_mode",
    "max_episode_steps",
    "action_scale",
    "distance_threshold",
    "fixed_goal",
    "start",
)


def task_kwargs(env_name: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """The training env's kwargs that ``env_name``'s factory names as parameters (the task
    settings), without the robot-selection keys; for the arm reachers, ``ARM_TASK_KEYS`` only."""
    if env_name.startswith("arm-reach"):
        return {k: v for k, v in kwargs.items() if k in ARM_TASK_KEYS}
    import inspect

    from teachbot.registry import get, has

    if not has("env", env_name):
        return {}
    params = inspect.signature(get("env", env_name).factory).parameters
    named = {n for n, p in params.items() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    return {k: v for k, v in kwargs.items() if k in named and k not in ROBOT_KEYS}
