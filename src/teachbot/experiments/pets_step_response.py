"""``pets-step-response``: Teaching Real Robots Fig. 9, the arm reaching a point, over PETS iterations.

Procedure (per seed): the ``arm-reach`` arm starts at HOME with the fixed goal (0.17, 0, 0.17);
iteration 0 is one episode of uniform random actions (the warm-up); every iteration k >= 1 is one
planned episode (MPC with CEM over the ensemble, replanning every 50 ms step) after the model has
been retrained on everything collected so far. The tool-to-goal distance over the episode is
recorded at the iterations of Teaching Real Robots Fig. 9 (1, 5, 8, 50), each a condition of the report:

* curve ``distance_cm`` over the episode's steps (mean +- 95 % CI over seeds);
* scalars ``final_error_cm``, ``overshoot_cm`` (past the goal along the start->goal line) and
  ``settling_steps`` (first step after which the tool stays within 2 cm; 51 = never settled).

Options (``--set key=value``): ``iterations`` (e.g. ``1,5,8,50``), ``preset`` (``realtime``,
``paper`` or ``arm``: :mod:`teachbot.agents.pets.presets`), ``agent.<field>`` (a PETSConfig
override on top of the preset), ``max_episode_steps`` (50), ``band`` (0.02 m).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register


@register(
    "experiment",
    "pets-step-response",
    description="PETS on the arm reaching a point: distance over an episode at iterations 1/5/8/50 (Teaching Real Robots Fig. 9)",
)
class PetsStepResponse(Experiment):
    lower_is_better = ("final_error_cm", "overshoot_cm", "settling_steps")
    default_seeds = 3
    option_docs: ClassVar[dict[str, str] | None] = {
        "iterations": "comma-separated PETS iterations to record, e.g. 1,5,8,50 (the conditions)",
        "preset": "planner preset of teachbot.agents.pets.presets (realtime | paper | arm ...)",
        "max_episode_steps": "steps per episode",
        "band": "settling band round the goal [m]",
        "agent.": "any PETSConfig field on top of the preset, e.g. agent.hidden=64 (teachbot config show pets)",
    }

    def __init__(self, **options: Any):
        super().__init__(**options)
        o = dict(options)
        self.iterations = tuple(int(s) for s in str(o.pop("iterations", "1,5,8,50")).split(",") if s.strip())
        self.preset = str(o.pop("preset", "realtime"))
        self.T = int(o.pop("max_episode_steps", 50))
        self.band = float(o.pop("band", 0.02))
        # ``agent.<field>=value``: PETSConfig overrides on top of the preset (e.g. agent.hidden=64)
        self.agent_overrides = {k[6:]: o.pop(k) for k in [k for k in o if k.startswith("agent.")]}
        from teachbot.agents.pets.presets import PRESETS

        if self.preset not in PRESETS:
            raise ValueError(f"preset={self.preset!r}: one of {', '.join(PRESETS)}")
        if not self.iterations or min(self.iterations) < 1:
            raise ValueError(f"iterations={self.iterations}: need positive iteration numbers")

    @property
    def conditions(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(f"iter{k}" for k in self.iterations)

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        import torch

        from teachbot.agents.base import build_agent
        from teachbot.agents.pets.presets import PRESETS
        from teachbot.agents.pets.rollout import run_episode, step_response
        from teachbot.buffers import ReplayBuffer
        from teachbot.registry import make_env

        torch.set_num_threads(1)
        iters = self.iterations  # quick mode shrinks the planner, the model and T, not the iterations
        T = 20 if quick else self.T
        env = make_env("arm-reach", goal_mode="fixed", max_episode_steps=T)
        ov = {**PRESETS[self.preset], **self.agent_overrides}
        if quick:
            ov.update(
                hidden=32, layers=2, population=30, elites=5, horizon=5, iterations=2, max_train_steps=100
            )
        agent = build_agent("pets", env.observation_space, env.action_space, ov, seed)
        buf = ReplayBuffer(100_000, env.observation_space, env.action_space)
        res = SeedResult()
        run_episode(env, agent, seed=seed, buffer=buf, random=True)  # iteration 0: random warm-up
        log = []
        for k in range(1, max(iters) + 1):
            stats = agent.on_episode_end(buf)  # retrain on everything so far
            ep = run_episode(env, agent, seed=seed * 1000 + k, buffer=buf)
            buf.end_episode()
            m = step_response(ep, self.band)
            log.append({"iteration": k, "env_steps": len(buf), **m, **stats})
            if k in iters:
                cond = f"iter{k}"
                res.curves[cond] = {
                    "distance_cm": Curve(
                        [float(t) for t in range(len(ep.distance))], [100 * float(d) for d in ep.distance]
                    )
                }
                res.scalars[cond] = {
                    "final_error_cm": 100 * m["final_error"],
                    "overshoot_cm": 100 * m["overshoot"],
                    "settling_steps": m["settling_steps"],
                    "settled": m["settled"],
                }
        res.extra["log"] = log
        res.extra["seed"] = seed
        res.extra["preset"] = {self.preset: ov}
        res.extra["episode_steps"] = T
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        import matplotlib.pyplot as plt

        from teachbot.plots import savefig

        conds = [c for c in self.conditions if all(c in r.curves for r in results)]
        if not conds:
            return ""
        fig, axes = plt.subplots(2, (len(conds) + 1) // 2, figsize=(9, 6), squeeze=False)
        for ax, c in zip(axes.flat, conds):
            for i, r in enumerate(results):
                cv = r.curves[c]["distance_cm"]
                ax.plot(cv.x, cv.y, lw=1, label=f"seed {r.extra.get('seed', i)}")
            ax.axhline(2.0, ls="--", c="k", lw=0.8)
            ax.set_title(f"iteration {c[4:]}")
            ax.set_xlabel("step (50 ms)")
            ax.set_ylabel("tool-to-goal distance [cm]")
        axes.flat[0].legend(fontsize=7)
        fig.tight_layout()  # the upper row's x labels and the lower row's titles overlapped
        savefig(fig, out_dir / "step_response.png")
        lines = [
            "## Step response (the layout of Teaching Real Robots, Fig. 9)",
            "",
            "![step response](step_response.png)",
            "",
            "| iteration | final error [cm] | overshoot [cm] | settling [steps] | settled |",
            "|---|---|---|---|---|",
        ]

        def cell(rows: list[dict[str, float]], key: str) -> str:
            v = [x[key] for x in rows]
            return f"{np.mean(v):.2f} ± {np.std(v):.2f}"

        for c in conds:
            s = [r.scalars[c] for r in results]
            lines.append(
                f"| {c[4:]} | {cell(s, 'final_error_cm')} | {cell(s, 'overshoot_cm')} | "
                f"{cell(s, 'settling_steps')} | {np.mean([x['settled'] for x in s]):.2f} |"
            )
        lines.append("")
        lines.append(
            f"(mean ± std over {len(results)} seeds; env steps before iteration k = {results[0].extra['episode_steps']} × k)"
        )
        return "\n".join(lines)
