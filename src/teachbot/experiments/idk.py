"""Seed 003 Fig. 3: "I don't know" vs epsilon-greedy on the grid grasper.

* ``idk-grid10`` / ``idk-grid20`` (Fig. 3a-d): 500 epochs on a 10 x 10 / 20 x 20 grid; steps to
  termination (goal or step limit) per epoch, with the IDK count and the epsilon-random count.
* ``idk-undecidable`` (Fig. 3e): grid 10, the object may leave the image by 5 cells, 100 epochs;
  success rate and steps.

An epoch is one attempt (episode) from an edge start, as in §VI ("every epoch was initialized with
the object at a random position within a random edge of the grid"); learning is online (one SGD step
after every action), and the curves are the training attempts themselves, as in the paper.

Pairing (§VI: "the initial position of the object in the control was used as the initial position in
the experimental setup for corresponding epochs"): for each seed every condition sees the same list
of starts (:func:`~teachbot.envs.grasp_grid.edge_starts`) and starts from the same initial weights
(the agent's seed), so the Welch tests compare methods, not luck of the draw.

Conditions: ``idk`` (the proposed method, with the agent's default ``idk_margin`` 0.5),
``idk-argmax`` (the same with the paper's strict argmax, ``idk_margin`` 0: an ablation), ``egreedy-1.0`` (epsilon 1, -0.05 every 10 epochs) and
``egreedy-0.5`` (epsilon 0.5, -0.01 every 10 epochs); ``--set conditions=idk,egreedy-1.0`` runs a
subset. ``--set epochs=N`` and agent fields
(``--set gamma=0.9``, ``--set revelation=0.5``, ``--set lr=0.1`` ...) override the defaults.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
from teachbot.buffers import Batch
from teachbot.config import override
from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts
from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register

SCHEDULES: dict[str, dict[str, Any]] = {
    "idk": {"mode": "idk"},
    "idk-argmax": {"mode": "idk", "idk_margin": 0.0},
    "egreedy-1.0": {"mode": "egreedy", "eps_start": 1.0, "eps_decay": 0.05},
    "egreedy-0.5": {"mode": "egreedy", "eps_start": 0.5, "eps_decay": 0.01},
}
_AGENT_FIELDS = {f.name for f in dataclasses.fields(IdkDQNConfig)}


def run_condition(
    grid: int,
    undecidable: bool,
    starts: list[tuple[int, int]],
    agent_cfg: IdkDQNConfig,
    seed: int,
    max_steps: int | None = None,
) -> tuple[dict[str, np.ndarray], IdkDQN]:
    """Train one agent online over ``len(starts)`` epochs; per-epoch arrays of what Fig. 3 plots."""
    env = GraspGridEnv(grid, max_steps=max_steps, undecidable=undecidable)
    agent = IdkDQN(env.observation_space, env.action_space, agent_cfg, seed=seed)
    n = len(starts)
    out = {
        k: np.zeros(n)
        for k in (
            "steps",
            "success",
            "idk",
            "eps_random",
            "epsilon",
            "loss",
            "q_abs_max",
            "optimal",
            "dark_steps",
        )
    }
    for ep, start in enumerate(starts):
        obs, info = env.reset(options={"start": start})
        out["optimal"][ep] = env.optimal_steps()
        done, t, losses, qmax, dark = False, 0, [], 0.0, 0
        while not done:
            a = agent.act(obs, explore=True)
            nobs, r, term, trunc, info = env.step(a)
            logs = agent.update(
                Batch(
                    obs[None],
                    np.asarray([a]),
                    np.asarray([r], np.float32),
                    nobs[None],
                    np.asarray([float(term)], np.float32),
                )
            )
            if "loss" in logs:
                losses.append(logs["loss"])
            dark += int(not info["visible"])
            obs, done, t = nobs, term or trunc, t + 1
        qmax = float(np.abs(agent.q_values(obs)).max())
        ep_log = agent.on_episode_end()
        out["steps"][ep], out["success"][ep] = t, info["is_success"]
        out["idk"][ep], out["eps_random"][ep], out["epsilon"][ep] = (
            ep_log["idk"],
            ep_log["eps_random"],
            ep_log["epsilon"],
        )
        out["loss"][ep] = float(np.mean(losses)) if losses else np.nan
        out["q_abs_max"][ep], out["dark_steps"][ep] = qmax, dark
    return out, agent


class _IdkExperiment(Experiment):
    grid: ClassVar[int] = 10
    epochs: ClassVar[int] = 500
    undecidable: ClassVar[bool] = False
    conditions: ClassVar[tuple[str, ...]] = ("idk", "egreedy-1.0", "egreedy-0.5", "idk-argmax")
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = (
        ("idk", "egreedy-1.0"),
        ("idk", "egreedy-0.5"),
        ("idk", "idk-argmax"),
        ("idk-argmax", "egreedy-1.0"),
    )
    lower_is_better = ("steps_mean", "steps_last100", "steps_over_optimal")
    default_seeds = 10

    def __init__(self, **options: Any):
        super().__init__(**options)
        self.n_epochs = int(options.get("epochs", self.epochs))
        self.max_steps = int(options["max_steps"]) if "max_steps" in options else None
        self.agent_overrides = {k: v for k, v in options.items() if k in _AGENT_FIELDS}
        unknown = set(options) - _AGENT_FIELDS - {"epochs", "max_steps", "conditions"}
        if unknown:
            raise ValueError(
                f"unknown option(s) {sorted(unknown)}; known: epochs, max_steps, conditions, "
                f"{sorted(_AGENT_FIELDS)}"
            )
        if "conditions" in options:  # e.g. --set conditions=idk,egreedy-1.0 (a smaller run)
            conds = tuple(c for c in str(options["conditions"]).replace(";", ",").split(",") if c)
            bad = [c for c in conds if c not in SCHEDULES]
            if bad or "idk" not in conds:
                raise ValueError(
                    f"conditions={options['conditions']!r}: need idk and any of {sorted(SCHEDULES)}"
                )
            self.conditions = conds  # type: ignore[misc]  # per-instance subset of the class default
            pairs = tuple(p for p in type(self).comparisons or () if p[0] in conds and p[1] in conds)
            self.comparisons = pairs  # type: ignore[misc]

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        epochs = min(self.n_epochs, 20) if quick else self.n_epochs
        starts = edge_starts(self.grid, epochs, seed)
        res = SeedResult(extra={"starts": [list(s) for s in starts]})
        x = [float(e) for e in range(1, epochs + 1)]
        last = min(100, epochs)
        for cond in self.conditions:
            cfg = override(IdkDQNConfig(), {**SCHEDULES[cond], **self.agent_overrides}, prefix="agent.")
            r, agent = run_condition(self.grid, self.undecidable, starts, cfg, seed, self.max_steps)
            res.curves[cond] = {
                "steps": Curve(x, r["steps"].tolist()),
                "random_actions": Curve(x, (r["idk"] + r["eps_random"]).tolist()),
                "success": Curve(x, r["success"].tolist()),
            }
            diverged = not np.isfinite(r["q_abs_max"]).all() or float(np.nanmax(r["q_abs_max"])) > 1e3
            res.scalars[cond] = {
                "success_rate": float(r["success"].mean()),
                "success_last100": float(r["success"][-last:].mean()),
                "steps_mean": float(r["steps"].mean()),
                "steps_last100": float(r["steps"][-last:].mean()),
                "steps_over_optimal": float((r["steps"][-last:] / r["optimal"][-last:]).mean()),
                "idk_per_epoch": float(r["idk"].mean()),
                "eps_random_per_epoch": float(r["eps_random"].mean()),
                "diverged": float(diverged),
            }
            res.extra[cond] = {
                k: v.tolist()
                for k, v in r.items()
                if k in ("idk", "eps_random", "epsilon", "loss", "q_abs_max", "dark_steps")
            }
            if cond == "idk" and not quick:
                from teachbot.embedded.export import export_agent

                export_agent(agent, out_dir / "idk_policy.npz", grid=self.grid)
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        """A Fig. 3-style plot: steps per epoch (IDK blue, epsilon-greedy red), IDK (green) and
        epsilon-random (yellow) steps per epoch; means over seeds, smoothed over 10 epochs."""
        import matplotlib.pyplot as plt

        from teachbot.plots import savefig

        def mean_curve(cond: str, key: str) -> np.ndarray:
            ys = []
            for r in results:
                if cond not in r.curves:
                    continue
                if key in r.curves[cond]:
                    ys.append(r.curves[cond][key].y)
                else:
                    ys.append(r.extra[cond][key])
            a = np.mean(np.asarray(ys, float), axis=0)
            k = min(10, len(a))
            return np.convolve(a, np.ones(k) / k, mode="valid")

        lines = ["## Fig. 3-style plots", ""]
        for eps in ("egreedy-1.0", "egreedy-0.5"):
            fig, ax = plt.subplots(figsize=(7, 4))
            for cond, key, colour, label in (
                (eps, "steps", "tab:red", f"{eps}: steps"),
                ("idk", "steps", "tab:blue", "IDK: steps"),
                ("idk", "idk", "tab:green", "IDK: 'I don't know' steps"),
                (eps, "eps_random", "gold", f"{eps}: epsilon-random steps"),
            ):
                y = mean_curve(cond, key)
                ax.plot(np.arange(len(y)) + 10, y, color=colour, label=label, lw=1.2)
            ax.set(
                xlabel="epoch",
                ylabel="steps (mean over seeds, 10-epoch window)",
                title=f"{type(self).__name__}: IDK vs {eps} ({len(results)} seeds)",
            )
            ax.legend(fontsize=8)
            name = f"fig3_{eps}.png"
            savefig(fig, out_dir / "plots" / name)
            lines += [f"![fig3 {eps}](plots/{name})", ""]
        return "\n".join(lines)


@register(
    "experiment",
    "idk-grid10",
    description="seed 003 Fig. 3a-b: IDK vs epsilon-greedy, 10x10 grid, 500 epochs",
)
class IdkGrid10(_IdkExperiment):
    grid, epochs, undecidable = 10, 500, False


@register(
    "experiment",
    "idk-grid20",
    description="seed 003 Fig. 3c-d: IDK vs epsilon-greedy, 20x20 grid, 500 epochs",
)
class IdkGrid20(_IdkExperiment):
    grid, epochs, undecidable = 20, 500, False


@register(
    "experiment",
    "idk-undecidable",
    description="seed 003 Fig. 3e: undecidable grid 10 (object may leave the image by 5), 100 epochs",
)
class IdkUndecidable(_IdkExperiment):
    grid, epochs, undecidable = 10, 100, True
