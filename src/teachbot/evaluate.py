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
from teachbot.train import coerce_env_kwargs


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
    video: int = 0,
    progress: bool = True,
    robot: str | None = None,
) -> dict[str, Any]:
    """Evaluate ``episodes`` noise-free episodes; write ``eval_<env>_<stamp>.json``/``.png`` and, with
    ``video`` > 0, that many of the same episodes as mp4 + filmstrip under ``videos/``.

    A tqdm bar counts episodes; the first Ctrl-C/SIGTERM stops after the present step and the
    files then hold the finished episodes only (``interrupted`` and ``episodes_done`` say so).
    ``res["outputs"]`` lists every file written. ``robot``: evaluate on this robot spec
    (:mod:`teachbot.robots.spec`) instead of the run's robot, with the run's task settings (an arm
    reacher on a REST arm runs in ``arm-reach-rest``, as ``teachbot deploy`` does).
    """
    import matplotlib.pyplot as plt

    from teachbot.interrupt import EpisodeBar, StopOnSignal
    from teachbot.plots import savefig
    from teachbot.rollout import RolloutResult, rollout

    run = RunDir(run_dir, create=False)
    cfg = run.read_config()
    env_name = env or cfg["env"]
    kwargs = dict(cfg["env_kwargs"]) if env is None else {}
    if robot is not None:
        from teachbot.envs.spec import deploy_env, task_kwargs

        env_name = deploy_env(cfg["env"], robot, env)
        kwargs = {**task_kwargs(env_name, kwargs), "robot": robot}
    kwargs.update(coerce_env_kwargs(env_name, env_overrides or {}))
    if video > 0:  # fail before evaluating if this env cannot render
        from teachbot.video import make_render_env

        make_render_env(env_name, kwargs, probe=True).close()
    e = make_env(env_name, **kwargs)
    agent = load_agent(run_dir, e.observation_space, e.action_space)
    bar = EpisodeBar(episodes, f"eval {env_name}", disable=not progress)
    try:
        with StopOnSignal() as stop:  # the same episodes as train.evaluate (stream 1, no noise)
            r = rollout(e, agent, n_episodes=episodes, seed=seed, stream=1, callbacks=[bar, stop])
    finally:
        bar.close()
        e.close()
    k = len(r.returns) - (0 if stop.last_done else 1)  # a cut-short episode is not counted
    if k == 0:
        raise KeyboardInterrupt  # stopped inside the first episode: nothing to write
    part = RolloutResult(r.returns[:k], r.lengths[:k], r.infos[:k], r.seeds[:k], r.steps, r.stopped)
    res = part.summary()
    res.update({"env": env_name, "episodes": episodes, "episodes_done": k, "seed": seed})
    res["interrupted"] = stop.signal  # None, or the signal that stopped it after k episodes
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"eval_{env_name.replace('/', '_')}_{stamp}"
    outputs = [run.path / f"{name}.json", run.plots / f"{name}.png"]
    if video > 0 and not stop.signal:
        from teachbot.video import record_episodes

        made = record_episodes(env_name, kwargs, agent, min(video, episodes), seed, run.videos, name)
        res["videos"] = [str(m["mp4"]) for m in made if m["mp4"]]
        if not res["videos"]:
            from teachbot.extras import missing_message

            res["video_note"] = "filmstrips only: " + missing_message("av", "mp4 videos")
        res["filmstrips"] = [str(m["filmstrip"]) for m in made]
        outputs += [Path(p) for p in res["videos"] + res["filmstrips"]]
    res["outputs"] = [str(p) for p in outputs]
    run.record(*[p.relative_to(run.path).as_posix() for p in outputs])  # --force may remove them
    atomic_write_json(outputs[0], res)
    fig, ax = plt.subplots(1, 2 if "final_distances" in res else 1, figsize=(9, 3.4), squeeze=False)
    ax[0, 0].hist(res["returns"], bins=min(20, episodes))
    ax[0, 0].set(
        xlabel="episode return", ylabel="episodes", title=f"{env_name}: success {res['success_rate']:.2f}"
    )
    if "final_distances" in res:
        ax[0, 1].hist(np.asarray(res["final_distances"]) * 100, bins=min(20, episodes))
        ax[0, 1].set(xlabel="final distance to goal [cm]", ylabel="episodes", title="final error")
    savefig(fig, outputs[1])
    return res
