"""Robotic Grasper using Raspberry Pi Fig. 3: "I don't know" vs epsilon-greedy on the grid grasper.

* ``idk-grid10`` / ``idk-grid20`` (Fig. 3a-d): 500 epochs on a 10 x 10 / 20 x 20 grid.
* ``idk-undecidable`` (Fig. 3e): grid 10, the object may leave the image by 5 cells, 100 epochs.

**How the paper counts (§VI, Fig. 3).** An epoch is one attempt from an edge start ("every epoch was
initialized with the object at a random position within a random edge of the grid"), ending at the
goal or in failure (the step limit); Fig. 3 plots the steps of each epoch. "Successful ... 91 % of
the time" (Fig. 3e) is the fraction of the run's epochs - all 100 of them, during online learning,
with no moving window - that end at the goal. We measure exactly that per seed
(``success_rate``); ``steps_mean`` is the mean of Fig. 3's curve (steps per epoch over all epochs).
The paper ran one run per method; we run seeds and compare per-seed values.

Pairing (§VI: "the initial position of the object in the control was used as the initial position in
the experimental setup for corresponding epochs"): for each seed every condition sees the same list
of starts (:func:`~teachbot.envs.grasp_grid.edge_starts`) and the same initial weights.

Conditions (agent fields in :data:`SCHEDULES`): ``idk`` - the paper's rule (strict argmax over the
8 outputs, ``idk_margin=0``, Keras' zero IDK bias); ``idk-bias1`` - the same with the IDK output's
bias starting at 1 (above every return); ``idk-margin`` - this project's departure and the agent's
default, IDK also wins when the best other action beats it by less than 0.5; ``idk-heads`` - a
departure from the paper's mechanism, IDK where 5 bootstrapped heads disagree on the action
(``idk_rule="heads"``, :mod:`teachbot.agents.idk_dqn.heads`; not a default condition, run it with
``--set conditions=...``); ``egreedy-1.0`` (epsilon 1, -0.05 every 10 epochs: the
control of Fig. 3c-e) and ``egreedy-0.5`` (0.5, -0.01: Fig. 3b); ``*-noclip`` - the same without the
target clipping stabilisation (``target_clip=False``), to measure its effect; ``*-store`` - the
revelation drawn once when a step is stored instead of at each replay (``reveal_at="store"``).

The hypotheses registered before the 20-seed runs (H1, H1m, H1b, H2, H2m, H3, H3m, the step-limit
sensitivity), the metric, the tests and the results, misses included:
docs/reproduction/robotic-grasper-raspberry-pi.md. What every run reports:

* Divergence (every run): ``diverged`` (max |Q| > 1e3 or non-finite in any epoch) is 0 with target
  clipping at lr 0.3.
* Diagnostics (not tested): steps per epoch of IDK, of epsilon-random actions and of no-ops (a move
  into a joint stop or a failed grasp), the fraction of all sim images in which IDK is the strict
  argmax, the epoch of the first success and the success-rate ceiling it implies.

``--set conditions=idk,egreedy-1.0`` runs a subset; ``--set epochs=N``, ``--set max_steps=N`` and
agent fields (``--set gamma=0.9``, ``--set revelation=0.5`` ...) override the defaults.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
from teachbot.agents.idk_dqn.network import IDK as IDK_OUT
from teachbot.buffers import Batch
from teachbot.config import describe, override
from teachbot.envs.grasp_grid import GraspGridEnv, edge_starts
from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.registry import register

_EG1 = {"mode": "egreedy", "eps_start": 1.0, "eps_decay": 0.05}
_PAPER = {"mode": "idk", "idk_margin": 0.0}  # the paper's rule: IDK only as the strict argmax
SCHEDULES: dict[str, dict[str, Any]] = {
    "idk": _PAPER,
    "idk-margin": {"mode": "idk", "idk_margin": 0.5},
    "egreedy-1.0": _EG1,
    "egreedy-0.5": {"mode": "egreedy", "eps_start": 0.5, "eps_decay": 0.01},
    "idk-noclip": {**_PAPER, "target_clip": False},
    "idk-margin-noclip": {"mode": "idk", "idk_margin": 0.5, "target_clip": False},
    "egreedy-1.0-noclip": {**_EG1, "target_clip": False},
    "idk-store": {**_PAPER, "reveal_at": "store"},
    "idk-margin-store": {"mode": "idk", "idk_margin": 0.5, "reveal_at": "store"},
    "idk-bias1": {**_PAPER, "idk_bias": 1.0},  # the IDK output starts above every return
    "idk-heads": {"mode": "idk", "idk_rule": "heads"},  # IDK where bootstrapped heads disagree
}
#: every pair an experiment tests (those whose two conditions it runs)
COMPARISONS: tuple[tuple[str, str], ...] = (
    ("idk", "egreedy-1.0"),
    ("idk-margin", "egreedy-1.0"),
    ("idk", "idk-margin"),
    ("idk", "egreedy-0.5"),
    ("idk-margin", "egreedy-0.5"),
    ("idk", "idk-noclip"),
    ("idk-margin", "idk-margin-noclip"),
    ("egreedy-1.0", "egreedy-1.0-noclip"),
    ("idk", "idk-store"),
    ("idk-margin", "idk-margin-store"),
    ("idk", "idk-bias1"),
    ("idk-bias1", "egreedy-1.0"),
    ("idk-heads", "egreedy-1.0"),
    ("idk-heads", "idk-margin"),
    ("idk-heads", "egreedy-0.5"),
)
_AGENT_FIELDS = {f.name for f in dataclasses.fields(IdkDQNConfig)}
DIVERGED_Q = 1e3  # |Q| above this (true values lie in [-1/(1-gamma), 1]) or non-finite: diverged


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
    probe = probe_images(grid)  # max |Q| over every image the sim can show, after each epoch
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
            "noop_steps",
            "idk_states",
            "q_spread",
        )
    }
    for ep, start in enumerate(starts):
        obs, info = env.reset(options={"start": start})
        out["optimal"][ep] = env.optimal_steps()
        done, t, losses, dark, noop = False, 0, [], 0, 0
        while not done:
            a = agent.act(obs, explore=True)
            before = info["object"]
            nobs, r, term, trunc, info = env.step(a)
            noop += int(info["object"] == before and not term)  # a move into a stop, or a failed grasp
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
        with np.errstate(all="ignore"):
            qmax = float(np.abs(agent.q.forward(probe)).max())
            qp = agent.q_batch(probe)  # the heads rule: the mean over heads
            # diagnostics of the IDK rule: in what fraction of all images IDK is the strict argmax
            # (the heads rule: where its heads disagree), and how far apart the 8 values are (a
            # collapse to one floor makes IDK win by noise)
            out["idk_states"][ep] = float(
                agent.idk_images(probe).mean()
                if agent.n_heads > 1
                else (qp[:, IDK_OUT] > qp[:, :IDK_OUT].max(1)).mean()
            )
            out["q_spread"][ep] = float(np.median(qp.max(1) - qp.min(1)))
        ep_log = agent.on_episode_end()
        out["steps"][ep], out["success"][ep] = t, info["is_success"]
        out["idk"][ep], out["eps_random"][ep], out["epsilon"][ep] = (
            ep_log["idk"],
            ep_log["eps_random"],
            ep_log["epsilon"],
        )
        out["loss"][ep] = float(np.mean(losses)) if losses else np.nan
        out["q_abs_max"][ep], out["dark_steps"][ep], out["noop_steps"][ep] = qmax, dark, noop
    return out, agent


def probe_images(grid: int) -> np.ndarray:
    """Every distinct image of the (undecidable) grid: each cell at each zoom level, and black."""
    from teachbot.robots.pi_arm.grid_world import render_image

    imgs = [render_image(grid, r, c, z).reshape(-1) for r in range(grid) for c in range(grid) for z in (0, 1)]
    return np.asarray(imgs + [np.zeros(grid * grid, np.float32)], np.float32)


class IdkExperiment(Experiment):
    grid: ClassVar[int] = 10
    epochs: ClassVar[int] = 500
    undecidable: ClassVar[bool] = False
    conditions: ClassVar[tuple[str, ...]] = ("idk", "idk-margin", "egreedy-1.0", "egreedy-0.5")
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = None  # set per instance: COMPARISONS
    lower_is_better = ("steps_mean", "steps_last100", "steps_over_optimal", "diverged")
    x_label = "epoch (one grasp attempt)"
    default_seeds = 20
    option_docs: ClassVar[dict[str, str] | None] = {
        "epochs": "training epochs per condition (at most 20 with --quick)",
        "max_steps": "steps per episode (default: the env's 10 x grid)",
        "conditions": "comma-separated subset of the conditions, e.g. idk,egreedy-1.0",
        **{name: f"idk-dqn agent field (no prefix): {doc}" for name, _t, _d, doc in describe(IdkDQNConfig)},
    }

    def __init__(self, **options: Any):
        super().__init__(**options)  # refuses names not in option_docs
        self.n_epochs = int(options.get("epochs", self.epochs))
        self.max_steps = int(options["max_steps"]) if "max_steps" in options else None
        self.agent_overrides = {k: v for k, v in options.items() if k in _AGENT_FIELDS}
        conds = type(self).conditions
        if "conditions" in options:  # e.g. --set conditions=idk,egreedy-1.0 (a smaller run)
            conds = tuple(c for c in str(options["conditions"]).replace(";", ",").split(",") if c)
            bad = [c for c in conds if c not in SCHEDULES]
            if bad or not conds:
                raise ValueError(f"conditions={options['conditions']!r}: need some of {sorted(SCHEDULES)}")
        self.conditions = conds  # type: ignore[misc]  # per-instance subset of the class default
        self.comparisons = tuple(p for p in COMPARISONS if p[0] in conds and p[1] in conds)  # type: ignore[misc]
        # seeds/<seed>/idk_policy.npz: the network of the agent's default rule (idk-margin) when it
        # runs, else the paper's rule's (idk); none when neither runs
        self.exported_condition = next((c for c in ("idk-margin", "idk", "idk-heads") if c in conds), None)

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        epochs = min(self.n_epochs, 20) if quick else self.n_epochs
        starts = edge_starts(self.grid, epochs, seed)
        res = SeedResult(extra={"starts": [list(s) for s in starts]})
        x = [float(e) for e in range(1, epochs + 1)]
        last = min(100, epochs)
        for cond in self.conditions:
            cfg = override(IdkDQNConfig(), {**SCHEDULES[cond], **self.agent_overrides}, prefix="agent.")
            cpu0 = time.process_time()
            r, agent = run_condition(self.grid, self.undecidable, starts, cfg, seed, self.max_steps)
            res.extra.setdefault("cpu_s", {})[cond] = time.process_time() - cpu0
            res.extra.setdefault("loadavg", {})[cond] = os.getloadavg()[0]
            res.curves[cond] = {
                "steps": Curve(x, r["steps"].tolist()),
                "random_actions": Curve(x, (r["idk"] + r["eps_random"]).tolist()),
                "success": Curve(x, r["success"].tolist()),
            }
            q = r["q_abs_max"]
            diverged = not np.isfinite(q).all() or float(np.nanmax(q)) > DIVERGED_Q
            res.scalars[cond] = {
                "success_rate": float(r["success"].mean()),  # the paper's: all epochs of the run
                "success_last20": float(r["success"][-min(20, epochs) :].mean()),
                "steps_mean": float(r["steps"].mean()),  # the mean of Fig. 3's curve
                "steps_last100": float(r["steps"][-last:].mean()),
                "steps_over_optimal": float((r["steps"][-last:] / r["optimal"][-last:]).mean()),
                "idk_per_epoch": float(r["idk"].mean()),
                "noop_per_epoch": float(r["noop_steps"].mean()),
                "idk_state_frac": float(r["idk_states"].mean()),
                "q_spread": float(r["q_spread"].mean()),
                "eps_random_per_epoch": float(r["eps_random"].mean()),
                "diverged": float(diverged),
                "q_abs_max": float(np.nanmax(q)) if np.isfinite(q).any() else float("inf"),
            }
            res.extra[cond] = {
                k: v.tolist()
                for k, v in r.items()
                if k
                in (
                    "idk",
                    "eps_random",
                    "epsilon",
                    "loss",
                    "q_abs_max",
                    "dark_steps",
                    "noop_steps",
                    "idk_states",
                )
            }
            if cond == self.exported_condition:  # --quick too: the policy file the docs promise
                from teachbot.embedded.export import export_agent

                export_agent(agent, out_dir / "idk_policy.npz", grid=self.grid)
        return res

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        """The paper's figures: success rate and steps per epoch with 95 % bootstrap intervals over
        seeds, Welch tests (none at n < 3) and Fig. 3-style curves."""
        from teachbot.experiments.idk_report import idk_report

        return idk_report(self, results, out_dir)


@register(
    "experiment",
    "idk-grid10",
    description="Sreedhar Fig. 3a-b: IDK vs epsilon-greedy, 10x10 grid, 500 epochs",
)
class IdkGrid10(IdkExperiment):
    grid, epochs, undecidable = 10, 500, False


@register(
    "experiment",
    "idk-grid20",
    description="Sreedhar Fig. 3c-d: IDK vs epsilon-greedy, 20x20 grid, 500 epochs",
)
class IdkGrid20(IdkExperiment):
    grid, epochs, undecidable = 20, 500, False
    conditions = ("idk", "idk-margin", "egreedy-1.0")


@register(
    "experiment",
    "idk-undecidable",
    description="Sreedhar Fig. 3e: undecidable grid 10 (object may leave the image by 5), 100 epochs",
)
class IdkUndecidable(IdkExperiment):
    grid, epochs, undecidable = 10, 100, True
    conditions = ("idk", "idk-margin", "egreedy-1.0", "egreedy-0.5", "idk-bias1")
