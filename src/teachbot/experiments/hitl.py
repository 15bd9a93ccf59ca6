"""Experiments A-G of Human-in-the-loop Transfer Learning §4: ``teachbot experiment hitl-a`` ... ``hitl-g``.

Every seed runs the whole method once: a 100-step random walk from the centre of the static arena,
Algorithm-2 annotation, 4-30-4 pre-training, then for each condition a fresh robot and network
(pre-trained + transferred, or random: "scratch") that acts greedily and learns online from U(a)
after every step (Algorithm 3). Within a seed the two arms of a comparison share the random walk,
the pre-trained network and the random init of the 8 history columns, so they differ only in
the pre-training.

Per condition and seed: min healthy sensor per step, its 10-step average (Figs 4, 6, 8, 10, 12, 16),
the online MSE loss (Figs 5c, 7c, 9c, 11c, 13c), collision counts and the trajectory. The report
lays the Welch t-tests out like Tables 2-3 twice: per step for one robot (the paper's test: the
per-step minimum readings of one run with vs one run without pre-training) and per seed (the mean
minimum reading of each of N independent runs), and says where they disagree. t > 0: the
pre-trained robot kept further from obstacles.

Options (``--set``): ``steps=N`` (episode length), ``agent.<field>=value`` (any HitlConfig field).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.config import override
from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.experiments.hitl_report import hitl_report, moving_average
from teachbot.registry import register
from teachbot.rollout import Callback, FunctionPolicy, Step, rollout

START = {"left": "bottom-left", "centre": "bottom-centre", "right": "bottom-right"}


class _RobotRun(Callback):
    """Per step: the online update (Algorithm 3) and the readings the report plots."""

    def __init__(self, env: Any, agent: Any, learn: bool, policy: str):
        self.env, self.agent, self.learn, self.policy = env, agent, learn, policy
        self.poses: list[Any] = []
        self.mins: list[float] = []
        self.losses: list[float] = []
        self.hits: list[int] = []
        self.acts: list[Any] = []
        self.obstacle: list[Any] = []

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        self.poses = [self.env.unwrapped.robot_state.sensors["pose"].tolist()]

    def on_step(self, step: Step) -> None:
        a, info = step.action, step.info
        if self.learn and self.policy == "agent":
            self.losses.append(
                self.agent.learn(step.obs[None], np.asarray(a)[None], step.next_obs[None])["loss"]
            )
        self.mins.append(info["min_sensor"])
        self.hits.append(int(info["collision"]))
        self.acts.append(np.asarray(a).tolist())
        self.poses.append(info["pose"].tolist())
        if "obstacle" in info:
            self.obstacle.append(info["obstacle"].tolist())


def run_robot(
    env: Any, agent: Any, steps: int, seed: int, learn: bool = True, policy: str = "agent"
) -> dict[str, Any]:
    """One robot run: ``steps`` greedy actions with an online update after each (Algorithm 3)."""
    rng = np.random.default_rng(seed + 99)
    outs: list[Any] = []

    def act(obs: Any) -> np.ndarray:
        if policy == "random":
            return np.asarray(rng.integers(4))
        outs.append(agent.outputs(obs).tolist())
        return agent.act(obs, explore=False)

    rec = _RobotRun(env, agent, learn, policy)
    rollout(env, FunctionPolicy(act), seeds=[seed], n_steps=steps, callbacks=[rec])
    env.close()
    weights = {}
    if policy == "agent":  # §4.5: do the output rows of actions towards a faulty sensor shrink?
        weights = {
            "out_row_norm": agent.net.fc2.weight.detach().norm(dim=1).tolist(),
            "in_col_norm": agent.net.fc1.weight.detach().norm(dim=0).tolist(),
        }
    return {
        **weights,
        "mins": rec.mins,
        "losses": rec.losses,
        "hits": rec.hits,
        "actions": rec.acts,
        "poses": rec.poses,
        "outputs": outs,
        "obstacle": rec.obstacle,
    }


class HitlExperiment(Experiment):
    """Subclasses fill ``cases``: condition -> (env kwargs, pre-trained?, learn?, policy)."""

    cases: ClassVar[dict[str, tuple[dict[str, Any], bool, bool, str]]] = {}
    steps: ClassVar[int] = 50
    agent_defaults: ClassVar[dict[str, Any]] = {}
    default_seeds = 20
    lower_is_better = ("collisions", "mean_loss")
    option_docs: ClassVar[dict[str, str] | None] = {
        "steps": "robot steps of each run (episode length)",
        "agent.": "any HitlConfig field, e.g. agent.lr=0.1 (teachbot config show hitl)",
    }

    def __init__(self, **options: Any):
        super().__init__(**options)
        from teachbot.agents.hitl.agent import HitlConfig

        ag = {**self.agent_defaults, **{k[6:]: v for k, v in options.items() if k.startswith("agent.")}}
        self.agent_cfg = override(HitlConfig(), ag, prefix="agent.")
        self.n_steps = int(options.get("steps", self.steps))

    @property
    def conditions(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self.cases)

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        import torch

        from teachbot.agents.hitl.agent import HitlAgent, annotated_data, pretrain_from_config
        from teachbot.envs.arena import make_arena

        torch.set_num_threads(1)
        cfg = override(self.agent_cfg, {"pretrain_epochs": 40}) if quick else self.agent_cfg
        readings, labels = annotated_data(cfg, seed)
        pre = pretrain_from_config(cfg, seed, readings, labels)
        res = SeedResult(
            extra={
                "pretrain_loss": pre.losses,
                "pretrain_accuracy": pre.accuracy,
                "label_counts": np.bincount(labels[labels >= 0], minlength=4).tolist(),
                "runs": {},
                "seed": seed,
            }
        )
        for cond, (env_kw, pretrained, learn, policy) in self.cases.items():
            env = make_arena(max_episode_steps=self.n_steps, **env_kw)
            agent = HitlAgent(
                env.observation_space,
                env.action_space,
                override(cfg, {"pretrain": pretrained}),
                seed,
                pretrained=pre,
            )
            run = run_robot(env, agent, self.n_steps, seed, learn, policy)
            x = [float(t) for t in range(1, self.n_steps + 1)]
            res.curves[cond] = {
                "min_sensor_avg10": Curve(x, moving_average(np.array(run["mins"])).tolist()),
                "collisions_cumulative": Curve(x, np.cumsum(run["hits"]).astype(float).tolist()),
            }
            if run["losses"]:
                res.curves[cond]["loss"] = Curve(x, run["losses"])
            res.scalars[cond] = {
                "mean_min_sensor": float(np.mean(run["mins"])),
                "collisions": float(sum(run["hits"])),
                "final_min_sensor_avg10": float(moving_average(np.array(run["mins"]))[-1]),
            }
            if run["losses"]:
                res.scalars[cond]["mean_loss"] = float(np.mean(run["losses"]))
            res.extra["runs"][cond] = run
        return res

    @property
    def comparisons(self) -> tuple[tuple[str, str], ...]:  # type: ignore[override]
        return tuple(
            (c, c.replace("pretrain", "scratch"))
            for c in self.cases
            if "pretrain" in c and c.replace("pretrain", "scratch") in self.cases
        )

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        return hitl_report(self, results, out_dir)


def _pair(name: str, env_kw: dict[str, Any]) -> dict[str, tuple[dict[str, Any], bool, bool, str]]:
    return {
        f"{name}/scratch": (env_kw, False, True, "agent"),
        f"{name}/pretrain": (env_kw, True, True, "agent"),
    }


@register(
    "experiment",
    "hitl-a",
    description="Oriyama et al. Exp. A: pre-trained 4-30-4 network alone (no RL) vs untrained and random",
)
class HitlA(HitlExperiment):
    cases = {
        "pretrained": ({"history": 1}, True, False, "agent"),
        "untrained": ({"history": 1}, False, False, "agent"),
        "random": ({"history": 1}, False, False, "random"),
    }

    @property
    def comparisons(self) -> tuple[tuple[str, str], ...]:  # type: ignore[override]
        return (("pretrained", "untrained"), ("pretrained", "random"))


@register(
    "experiment",
    "hitl-b",
    description="Oriyama et al. Exp. B: online RL without pre-training from three starts",
)
class HitlB(HitlExperiment):
    cases = {f"{k}/scratch": ({"start": v}, False, True, "agent") for k, v in START.items()}


@register(
    "experiment",
    "hitl-c",
    description="Oriyama et al. Exp. C / Table 2: RL with vs without pre-training from three starts",
)
class HitlC(HitlExperiment):
    cases = {k: v for s, st in START.items() for k, v in _pair(s, {"start": st}).items()}


@register(
    "experiment",
    "hitl-d",
    description="Oriyama et al. Exp. D: moving obstacle robot (70 % duty), with vs without pre-training",
)
class HitlD(HitlExperiment):
    cases = _pair("dynamic", {"moving_obstacle": True})


@register(
    "experiment",
    "hitl-e",
    description="Oriyama et al. Exp. E / Table 3: one faulty sensor (+U(-150,150)), 70 steps",
)
class HitlE(HitlExperiment):
    steps = 70
    cases = {
        k: v for s in ("front", "rear", "left", "right") for k, v in _pair(s, {"faulty_sensor": s}).items()
    }


@register("experiment", "hitl-f", description="Oriyama et al. Exp. F: one motor at half speed, 70 steps")
class HitlF(HitlExperiment):
    steps = 70
    cases = {k: v for m in ("left", "right") for k, v in _pair(f"{m}-motor", {"faulty_motor": m}).items()}


@register(
    "experiment",
    "hitl-g",
    description="Oriyama et al. Exp. G: continuous speed control, sigmoid(0.5 x) outputs",
)
class HitlG(HitlExperiment):
    cases = _pair("continuous", {"continuous": True})
    agent_defaults = {"output_k": 0.5}
