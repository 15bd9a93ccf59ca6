"""Lifelong Learning Perspective (Thrun 1994) §IV: learning to navigate to a marker with and without action models.

``ebnn-static``     marker fixed for the whole experiment (Fig. 6; paper: < 19 episodes with models, 24 without)
``ebnn-moving``     marker moved every episode (paper: < 25 with, 35 without)
``ebnn-obstacles``  trained without obstacles, tested with obstacles on the path (Fig. 7; paper: > 90 % with models)
``ebnn-transfer``   models learned in room A (task A), used in room B with another marker (task B);
                    ``ebnn-own`` is the in-domain reference (models learned in room B itself)

Each seed trains the action models once on random exploration (or loads them from the knowledge
store, ``--set store=DIR``), then learns Q twice from the same episode seeds: ``ebnn`` (with the
models) and ``qlambda`` (plain Q-learning, no models). Criterion: the robot has *learned* after the
first run of ``streak`` (5) consecutive successful training episodes (ε-greedy, as trained);
``episodes_to_learn`` counts the episodes before that run, and is ``max_episodes`` when it never
happened (censored). Training then goes on to ``max_episodes`` (the paper's experiments had 25-40
episodes each, §IV; ``stop_at_criterion=true`` stops at the criterion instead) and the
greedy policy is tested on new starts: ``<test>`` is the final controller, ``<test>_at_criterion``
the controller as it was when the criterion was met.

The hypotheses registered before the 20-seed runs (H1-H4 and the attention measurement), the
protocol and the results, misses included: docs/reproduction/lifelong-learning-mobile-robot.md.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from teachbot.experiments.base import Curve, Experiment, SeedResult
from teachbot.io import atomic_save_torch, load_torch
from teachbot.registry import register
from teachbot.train import episode_seed


def _models(
    store_dir: Path,
    room: str,
    seed: int,
    n_examples: int,
    choices: tuple[int, ...] | None = None,
    form: str = "direct",
    world: dict[str, Any] | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Action models for ``room`` from the knowledge store, trained (and stored) if missing.

    ``choices``: the marker places the robot's earlier tasks used (None: all of the room's).
    ``form``: the models' output form (``agent.model_form``); residual entries keep the names they
    had before direct models existed, so an older store's models are found again. ``world``:
    obstacles in the exploration data (:data:`CALIBRATED_OBSTACLES`'s boxes; an ablation: the
    paper's models never saw obstacles)."""
    from teachbot.agents.ebnn.explore import collect_exploration
    from teachbot.agents.ebnn.models import ModelStore, train_action_models

    store = ModelStore(store_dir)
    name = (
        f"room{room}-seed{seed}-n{n_examples}"
        + ("" if choices is None else f"-m{''.join(map(str, choices))}")
        + ("" if form == "residual" else f"-{form}")
        + ("" if not world else "-obstacles")
    )
    if store.path(name).is_file():
        m = store.load(name)
        return m, m.meta
    extra = {k: v for k, v in (world or {}).items() if k not in ("room", "marker")}
    d = collect_exploration(
        n_examples, room=room, marker="moving", seed=10_000 + seed, marker_choices=choices, **extra
    )
    m = train_action_models(d["obs"], d["action"], d["reward"], d["next_obs"], 7, seed=seed, form=form)
    trained_on = {
        "room": room,
        "marker": "moving",
        "marker_places": "all" if choices is None else list(choices),
        "policy": "random",
        "obstacles": {k: list(v) if isinstance(v, tuple) else v for k, v in extra.items()},
        "examples": n_examples,
        "episodes": int(d["episodes"]),
        "seed": seed,
    }
    store.save(name, m, trained_on)
    m = store.load(name)  # what a later task sees: the stored, weights-only copy
    return m, m.meta


def learn(
    agent: Any,
    env_kwargs: dict[str, Any],
    seed: int,
    max_episodes: int,
    streak: int,
    keep: tuple[int, ...],
    stop: bool = True,
) -> dict[str, Any]:
    """Train ``agent`` episode by episode for ``max_episodes``, or (``stop``) until the first run of
    ``streak`` consecutive successes. ``learned_at`` is the number of episodes before that run
    (None when it never came), the same whether training stopped there or went on."""
    from teachbot.envs.nav.marker import NavMarkerEnv

    env = NavMarkerEnv(**env_kwargs)
    succ: list[float] = []
    lengths: list[int] = []
    traj: dict[str, Any] = {}
    learned_at = None
    at_criterion = None
    alphas: list[float] = []  # mean LOB* weight of the slopes fitted after each episode (EBNN only)
    for ep in range(max_episodes):
        o, info = env.reset(seed=episode_seed(seed, ep))
        poses = [info["pose"][:2].tolist()]
        obs_l: list[np.ndarray] = []
        N: list[np.ndarray] = []
        A: list[int] = []
        R: list[float] = []
        while True:
            a = int(agent.act(o, explore=True))
            no, r, term, trunc, info = env.step(a)
            obs_l.append(o)
            A.append(a)
            R.append(r)
            N.append(no)
            poses.append(info["pose"][:2].tolist())
            o = no
            if term or trunc:
                break
        stats = agent.add_episode(np.array(obs_l), np.array(A), np.array(R), np.array(N), term)
        if stats and "lob_alpha_mean" in stats:  # EBNN reports its mean LOB* weight
            alphas.append(stats["lob_alpha_mean"])
        succ.append(float(info["is_success"]))
        lengths.append(len(A))
        traj[str(ep)] = {"xy": poses, "success": succ[-1], "marker": env.batch.marker[0, :2].tolist()}
        if learned_at is None and len(succ) >= streak and all(succ[-streak:]):
            learned_at = ep + 1 - streak
            # the controller as it was when the criterion was met (tested beside the final one)
            at_criterion = {k: v.detach().clone() for k, v in agent.q.state_dict().items()}
            if stop:
                break
    n = len(succ)
    keep_eps = sorted({k if k >= 0 else n + k for k in keep if -n <= k < n})
    return {
        "success": succ,
        "lengths": lengths,
        "learned_at": learned_at,
        "lob_alpha_mean": float(np.mean(alphas)) if alphas else None,
        "trajectories": {str(k): traj[str(k)] for k in keep_eps},
        # Q weights at the criterion (None: never learned, or it was met at the last episode);
        # not JSON: the caller stores it beside the run
        "q_at_criterion": at_criterion,
    }


def greedy_test(agent: Any, n: int, seed: int, plot: int = 3, **env_kwargs: Any) -> dict[str, Any]:
    """Success rate of the greedy policy over ``n`` new starts, all robots at once (vectorised world)."""
    from teachbot.envs.nav.world import NavBatch

    b = NavBatch(n, **env_kwargs)
    obs = b.reset(seeds=[episode_seed(seed, i, stream=3) for i in range(n)])
    done = np.zeros(n, bool)
    success = np.zeros(n, bool)
    xy = [b.pose[:plot, :2].copy()]
    ends = np.full(plot, -1)
    for t in range(b.max_steps):
        a = agent.q_values(obs).argmax(-1)
        obs, _, term, trunc, info = b.step(a)
        success |= ~done & info["is_success"]
        newly = ~done & (term | trunc)
        ends[newly[:plot] & (ends < 0)] = t + 1
        done |= term | trunc
        xy.append(b.pose[:plot, :2].copy())
        if done.all():
            break
    paths = [np.array(xy)[: (ends[i] if ends[i] > 0 else len(xy)) + 1, i].tolist() for i in range(plot)]
    return {
        "success_rate": float(success.mean()),
        "paths": paths,
        "success": success[:plot].tolist(),
        "obstacles": b.obstacles[:plot].tolist(),
        "markers": b.marker[:plot, :2].tolist(),
        "room": b.room.name,
    }


def _occupancy_axes(ax: Any, room: str, boxes: list[list[float]] | None = None) -> None:
    """Draw the room's occupancy map (dark = occupied), like the paper's sonar maps."""
    from teachbot.envs.nav.world import NavBatch

    b = NavBatch(1, room=room, obstacles=len(boxes or []))
    if boxes:
        b.obstacles[0] = np.asarray(boxes, float)
    ax.imshow(
        1 - b.occupancy(0),
        cmap="gray",
        origin="lower",
        vmin=0,
        vmax=1,
        extent=(0, b.room.width, 0, b.room.depth),
    )
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel(f"x (room {room}, {b.room.width:g} m)", fontsize=7)
    ax.set_ylabel(f"y ({b.room.depth:g} m)", fontsize=7)


def _legend(fig: Any) -> None:
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color="tab:green", marker="o", ms=3, label="success"),
        Line2D([], [], color="tab:red", marker="o", ms=3, label="failure"),
        Line2D([], [], color="tab:blue", marker="s", ls="", label="start"),
        Line2D([], [], color="tab:orange", marker="x", ls="", mew=2, label="marker"),
        Line2D([], [], color="0.25", marker="s", ls="", label="occupied (walls, furniture, obstacles)"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8, frameon=False)


def _path(ax: Any, xy: list[list[float]], ok: bool, marker: list[float]) -> None:
    p = np.asarray(xy)
    ax.plot(p[:, 0], p[:, 1], "-o", ms=2.5, lw=1.2, color="tab:green" if ok else "tab:red")
    ax.plot(p[0, 0], p[0, 1], "s", ms=4, color="tab:blue")
    ax.plot(marker[0], marker[1], "x", ms=9, mew=2.5, color="tab:orange")


def trajectory_figures(
    results: list[SeedResult], out_dir: Path, conditions: tuple[str, ...], room: str
) -> str:
    """Fig. 6 (early and late training episodes) and Fig. 7 (greedy test runs) of the first seed."""
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    r = results[0]
    lines = ["## Trajectories (first seed; green: success, red: failure; x: marker, square: start)", ""]
    fig, axes = plt.subplots(len(conditions), 6, figsize=(15, 2.6 * len(conditions)), squeeze=False)
    for row, cond in enumerate(conditions):
        trajs = r.extra[cond]["trajectories"]
        for col, (k, tr) in enumerate(sorted(trajs.items(), key=lambda kv: int(kv[0]))[:6]):
            ax = axes[row, col]
            _occupancy_axes(ax, room)
            _path(ax, tr["xy"], bool(tr["success"]), tr["marker"])
            ax.set_title(f"{cond}: episode {int(k) + 1}", fontsize=8)
    _legend(fig)
    savefig(fig, out_dir / "plots" / "fig6_training_trajectories.png")
    lines += [
        "Training episodes (three early, three late), as in the paper's Fig. 6:",
        "",
        "![training trajectories](plots/fig6_training_trajectories.png)",
        "",
    ]
    tests = list(r.extra[conditions[0]]["tests"])
    fig, axes = plt.subplots(
        len(conditions), len(tests) * 3, figsize=(2.6 * 3 * len(tests), 2.6 * len(conditions)), squeeze=False
    )
    for row, cond in enumerate(conditions):
        for j, name in enumerate(tests):
            t = r.extra[cond]["tests"][name]
            for i in range(min(3, len(t["paths"]))):
                ax = axes[row, 3 * j + i]
                boxes = [bx for bx in t["obstacles"][i] if bx[0] > -5]
                _occupancy_axes(ax, t.get("room", room), boxes)
                _path(ax, t["paths"][i], bool(t["success"][i]), t["markers"][i])
                ax.set_title(
                    f"{cond}: {name.removeprefix('test_success').strip('_') or 'test'} {i + 1}", fontsize=8
                )
    _legend(fig)
    savefig(fig, out_dir / "plots" / "fig7_test_trajectories.png")
    lines += [
        "Greedy test runs after training (new starts; obstacles / moved marker where named), as in Fig. 7:",
        "",
        "![test trajectories](plots/fig7_test_trajectories.png)",
        "",
    ]
    ep = {c: [x.scalars[c]["episodes_to_learn"] for x in results] for c in conditions}
    lines += [
        "## Episodes to learn, per seed",
        "",
        "| seed | " + " | ".join(conditions) + " |",
        "|---|" + "---|" * len(conditions),
    ]
    lines += [
        f"| {i} | " + " | ".join(f"{ep[c][i]:.0f}" for c in conditions) + " |" for i in range(len(results))
    ]
    mv = [x.extra["models"]["val_rmse"] for x in results]
    lines += [
        "",
        f"Action models: held-out RMS error {np.mean(mv):.4f} (mean over seeds); trained on "
        f"{results[0].extra['models']['trained_on']}; "
        f"{results[0].extra['models'].get('form', 'residual')} form.",
    ]
    return "\n".join(lines)


class _NavExperiment(Experiment):
    """Shared loop; subclasses set the training task, the tests and the model room."""

    conditions: ClassVar[tuple[str, ...]] = ("ebnn", "qlambda")
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = (("ebnn", "qlambda"),)
    lower_is_better: ClassVar[tuple[str, ...]] = ("episodes_to_learn",)
    default_seeds: ClassVar[int] = 10
    train_task: ClassVar[dict[str, Any]] = {"room": "A", "marker": "fixed"}
    tests: ClassVar[dict[str, dict[str, Any]]] = {"test_success": {"room": "A", "marker": "fixed"}}
    models_room: ClassVar[str] = "A"
    #: training episodes per condition unless ``max_episodes`` says otherwise
    default_episodes: ClassVar[int] = 40
    #: marker places of the tasks the models' data came from (None: all places of the room)
    models_places: ClassVar[tuple[int, ...] | None] = None
    option_docs: ClassVar[dict[str, str] | None] = {
        "max_episodes": "training episodes per condition (default 40, ebnn-obstacles 20; 8 with --quick)",
        "streak": "consecutive successes that count as learned (default 5)",
        "test_episodes": "evaluation episodes per test (default 50; 10 with --quick)",
        "model_examples": "transitions used to train the action models (default 3000; 600 with --quick)",
        "store": "folder of action models to reuse across runs (default: OUT/seed-N/store)",
        "agent.": "an EBNNConfig / QLambdaConfig field, e.g. agent.lr=0.1",
        "model_obstacles": "true: the action models' exploration data have the calibrated obstacle "
        "test's boxes (one occluding 1.4-1.8 m box per episode); an ablation, the paper's models never "
        "saw obstacles (default false)",
        "stop_at_criterion": "stop training at the learning criterion (default false: train all "
        "max_episodes, as the paper's 25-40-episode experiments; the controller at the criterion "
        "is tested too, as <test>_at_criterion)",
    }

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        import torch

        from teachbot.agents.ebnn.agent import EBNNAgent, EBNNConfig, QLambdaAgent, QLambdaConfig
        from teachbot.config import override

        torch.set_num_threads(1)
        o = self.options
        max_eps = int(o.get("max_episodes", 8 if quick else self.default_episodes))
        streak = int(o.get("streak", 5))
        n_test = int(o.get("test_episodes", 10 if quick else 50))
        n_ex = int(o.get("model_examples", 600 if quick else 3000))
        stop = str(o.get("stop_at_criterion", False)).lower() in ("1", "true", "yes")
        agent_ov = {k[6:]: v for k, v in o.items() if k.startswith("agent.")}
        store = Path(o["store"]) if o.get("store") else out_dir / "store"
        form = override(EBNNConfig(), agent_ov).model_form
        obst = str(o.get("model_obstacles", False)).lower() in ("1", "true", "yes")
        world = CALIBRATED_OBSTACLES if obst else None
        models, meta = _models(store, self.models_room, seed, n_ex, self.models_places, form, world)
        res = SeedResult(
            extra={
                "models": {
                    "val_rmse": meta["val_rmse"],
                    "trained_on": meta["trained_on"],
                    "form": meta.get("form", "residual"),
                }
            }
        )
        from teachbot.envs.nav.marker import NavMarkerEnv

        space = NavMarkerEnv()
        for cond in self.conditions:
            if cond.startswith("ebnn"):
                # "ebnn-own": the in-domain reference, models trained in the task's own room;
                # "ebnn-own-matched": the same models, the slope term scaled so that its mean LOB*
                # weight (slope_gain x mean α) equals the transferred models' ("ebnn") in this seed
                own = cond.startswith("ebnn-own")
                cfg = override(EBNNConfig(), agent_ov)
                if cond == "ebnn-own-matched":
                    if cfg.slope_gain <= 0:
                        raise ValueError(
                            f"agent.slope_gain={cfg.slope_gain}: ebnn-own-matched scales the slope "
                            "term, so it needs slope_gain > 0"
                        )
                    a_tr, a_own = (res.scalars[c]["lob_alpha_mean"] for c in ("ebnn", "ebnn-own"))
                    cfg = override(cfg, {"slope_gain": cfg.slope_gain * a_tr / max(a_own, 1e-12)})
                agent: Any = EBNNAgent(
                    space.observation_space,
                    space.action_space,
                    cfg,
                    seed,
                    models=_models(store, self.train_task["room"], seed, n_ex, form=form, world=world)[0]
                    if own
                    else models,
                )
            else:
                agent = QLambdaAgent(
                    space.observation_space, space.action_space, override(QLambdaConfig(), agent_ov), seed
                )
            # the learned controller goes into the store too: experiments that train the same task
            # with the same settings (ebnn-static and ebnn-obstacles) learn it once
            key = json.dumps(
                [
                    cond,
                    self.train_task,
                    self.models_room,
                    *([] if self.models_places is None else [list(self.models_places)]),
                    seed,
                    max_eps,
                    streak,
                    n_ex,
                    sorted(agent_ov.items()),
                    {"stop": stop},
                    *([{"model_obstacles": True}] if obst and cond.startswith("ebnn") else []),
                    # the models' form and the slope weight are in the key unless they are the
                    # settings of the stores written before the form option (residual, 1.0),
                    # whose controllers are then found again; another form or weight learns anew
                    *(
                        [{"form": form, "slope_gain": agent.config.slope_gain}]
                        if cond.startswith("ebnn") and (form, agent.config.slope_gain) != ("residual", 1.0)
                        else []
                    ),
                ],
                sort_keys=True,
            )
            ck = store / "controllers" / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.pt"
            if ck.is_file():
                saved = load_torch(ck)
                agent.load_state_dict(saved["agent"])
                run = json.loads(saved["run"])
                q_crit = saved.get("q_at_criterion")
            else:
                run = learn(
                    agent, self.train_task, seed, max_eps, streak, keep=(0, 1, 2, -3, -2, -1), stop=stop
                )
                q_crit = run.pop("q_at_criterion")
                atomic_save_torch(
                    ck,
                    {
                        "agent": agent.state_dict(),
                        "run": json.dumps(run),
                        "key": key,
                        "q_at_criterion": q_crit,
                    },
                )
            learned = run["learned_at"] is not None
            n_learn = run["learned_at"] if learned else max_eps
            scal = {
                "episodes_to_learn": float(n_learn),
                "learned": float(learned),
                "train_success_rate": float(np.mean(run["success"])),
            }
            if run.get("lob_alpha_mean") is not None:  # controllers stored before it was recorded: none
                scal["lob_alpha_mean"] = run["lob_alpha_mean"]
                scal["slope_weight"] = agent.config.slope_gain * run["lob_alpha_mean"]
            tests: dict[str, Any] = {}
            scal.update(self.extra_metrics(agent, seed, n_test))
            for name, kw in self.tests.items():
                t = greedy_test(agent, n_test, seed, **kw)
                scal[name] = t["success_rate"]
                tests[name] = {k: v for k, v in t.items() if k != "success_rate"}
            if self.tests and q_crit is not None and not stop:
                # the same tests on the controller as it was at the criterion (the earlier
                # protocol); without a snapshot (never learned) it is the final controller
                final = {k: v.clone() for k, v in agent.q.state_dict().items()}
                agent.q.load_state_dict(q_crit)
                for name, kw in self.tests.items():
                    scal[f"{name}_at_criterion"] = greedy_test(agent, n_test, seed, plot=0, **kw)[
                        "success_rate"
                    ]
                agent.q.load_state_dict(final)
            elif self.tests:
                for name in self.tests:
                    scal[f"{name}_at_criterion"] = scal[name]
            res.scalars[cond] = scal
            x = list(range(1, max_eps + 1))
            res.curves[cond] = {
                "fraction_learned": Curve(
                    [float(v) for v in x], [float(learned and n_learn + streak <= k) for k in x]
                )
            }
            res.extra[cond] = {
                "trajectories": run["trajectories"],
                "tests": tests,
                "success": run["success"],
                "room": self.train_task["room"],
            }
        return res

    def extra_metrics(self, agent: Any, seed: int, n_test: int) -> dict[str, float]:
        """Per-condition scalars beyond the tests (none here; see :class:`EBNNAttention`)."""
        return {}

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        # the runner's report has the bootstrap intervals and Welch tests; this adds Figs. 6/7
        return trajectory_figures(results, out_dir, self.conditions, self.train_task["room"])


@register(
    "experiment", "ebnn-static", description="Thrun 1994 §IV: EBNN vs plain Q-learning, marker fixed (Fig. 6)"
)
class EBNNStatic(_NavExperiment):
    tests: ClassVar[dict[str, dict[str, Any]]] = {
        "test_success": {"room": "A", "marker": "fixed"},
        "test_success_obstacles": {"room": "A", "marker": "fixed", "obstacles": 1},
    }


@register(
    "experiment",
    "ebnn-moving",
    description="Thrun 1994 §IV: EBNN vs plain Q-learning, marker moved every episode",
)
class EBNNMoving(_NavExperiment):
    train_task: ClassVar[dict[str, Any]] = {"room": "A", "marker": "moving"}
    tests: ClassVar[dict[str, dict[str, Any]]] = {
        "test_success": {"room": "A", "marker": "moving"},
        "test_success_obstacles": {"room": "A", "marker": "moving", "obstacles": 1},
    }


#: The obstacle test of H1 (benchmarks/calib_ebnn_obstacles.py, frozen before any EBNN run on it):
#: one occluding box of 1.4-1.8 m on the way, 0.9 m from walls and furniture. Of the calibrated
#: candidates whose bearing-steering reference reaches >= 0.90 (here 0.938), the one where plain
#: Q-learning after 20 episodes does worst (0.359; the paper's premise, <= 0.30, is met by none).
CALIBRATED_OBSTACLES: dict[str, Any] = {
    "room": "A",
    "marker": "fixed",
    "obstacles": 1,
    "obstacle_size": (1.4, 1.8),
    "occlusion": True,
}


@register(
    "experiment",
    "ebnn-obstacles",
    description="Thrun 1994 Fig. 7: trained without obstacles, tested with "
    "obstacles on the path and with the marker moved",
)
class EBNNObstacles(_NavExperiment):
    """Fig. 7: trained on the static task without obstacles for 20 episodes (the paper's data scale),
    the final controller tested on the calibrated obstacle test (``test_success_calibrated``, H1),
    without obstacles, with the earlier 0.8-1.1 m boxes seen over, with two, and the marker moved."""

    default_episodes: ClassVar[int] = 20
    tests: ClassVar[dict[str, dict[str, Any]]] = {
        "test_success_calibrated": CALIBRATED_OBSTACLES,
        "test_success": {"room": "A", "marker": "fixed"},
        "test_success_obstacles": {"room": "A", "marker": "fixed", "obstacles": 1},
        "test_success_two_obstacles": {"room": "A", "marker": "fixed", "obstacles": 2},
        "test_success_marker_moved": {"room": "A", "marker": "moving"},
    }


@register(
    "experiment",
    "ebnn-transfer",
    description="lifelong transfer: action models learned in room A speed "
    "up learning in room B with another marker",
)
class EBNNTransfer(_NavExperiment):
    """``ebnn``: room-A models in room B; ``ebnn-own``: room B's own models; ``ebnn-own-matched``:
    room B's own models with the slope term scaled (per seed) to the transferred models' mean LOB*
    weight, so that "the transferred models help" is not "weaker slopes help"."""

    conditions: ClassVar[tuple[str, ...]] = ("ebnn", "qlambda", "ebnn-own", "ebnn-own-matched")
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = (
        ("ebnn", "qlambda"),
        ("ebnn-own", "qlambda"),
        ("ebnn", "ebnn-own"),
        ("ebnn", "ebnn-own-matched"),
    )
    train_task: ClassVar[dict[str, Any]] = {"room": "B", "marker": "fixed"}
    tests: ClassVar[dict[str, dict[str, Any]]] = {
        "test_success": {"room": "B", "marker": "fixed"},
        "test_success_obstacles": {"room": "B", "marker": "fixed", "obstacles": 1},
    }
    models_room: ClassVar[str] = "A"  # the models come from task A's room: that is the transfer


@register(
    "experiment",
    "ebnn-lifelong",
    description="lifelong transfer in one world: models learned during earlier tasks in room A "
    "(marker places 0-3) speed up a new task there (marker place 4)",
)
class EBNNLifelong(_NavExperiment):
    """The paper's lifelong sense (§I, §III): models acquired while doing earlier tasks in a world
    make a *new* task in that world faster to learn. The models' data come from the robot's earlier
    tasks in room A, the marker at places 0-3 (random actions, the marker moved between those
    places); the new task is the marker at place 4 (3.5, 8.0), which the models never saw."""

    train_task: ClassVar[dict[str, Any]] = {"room": "A", "marker": "fixed", "marker_index": 4}
    tests: ClassVar[dict[str, dict[str, Any]]] = {
        "test_success": {"room": "A", "marker": "fixed", "marker_index": 4},
        "test_success_obstacles": {"room": "A", "marker": "fixed", "marker_index": 4, "obstacles": 1},
    }
    models_places: ClassVar[tuple[int, ...] | None] = (0, 1, 2, 3)


@register(
    "experiment",
    "ebnn-attention",
    description="diagnosis: what the ebnn-static controllers attend to (|dQ/ds| per sensor "
    "group) and whether their action survives the obstacles' sonar/laser change",
)
class EBNNAttention(EBNNStatic):
    """Loads ``ebnn-static``'s controllers from the store (same task and settings: trained if
    missing) and measures, on greedy test episodes with one obstacle, the outcome (success / lost /
    cut), |∂Q(s, a*)/∂s| per sensor group near the obstacle and away from it, and the fraction of
    near-obstacle states whose greedy action is unchanged when the obstacle's effect on the percept
    is removed (``invariance``); see :mod:`teachbot.agents.ebnn.analysis`."""

    tests: ClassVar[dict[str, dict[str, Any]]] = {}

    def extra_metrics(self, agent: Any, seed: int, n_test: int) -> dict[str, float]:
        from teachbot.agents.ebnn.analysis import diagnose

        r = diagnose(agent, n_test, lambda i: episode_seed(seed, i, stream=3), room="A", obstacles=1)
        return {k: v for k, v in r.items() if k.endswith("per_sensor") or "_" not in k}

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        from teachbot.agents.ebnn.analysis import attention_figure

        attention_figure(results, self.conditions, out_dir / "plots" / "attention.png")
        return (
            "Mean |dQ(s, a*)/ds| per sensor (env units per percept unit), near an obstacle and away "
            "from it, mean and 95 % CI over seeds:\n\n![attention](plots/attention.png)\n"
        )
