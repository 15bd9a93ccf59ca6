"""``teachbot sweep``: train one env/agent pair over config ranges on Ray Tune; one report.

Each trial is an ordinary training run (``teachbot train`` with the trial's ``--set`` values) in
``OUT/trials/<trial>/``; the metric is the final evaluation's (``success_rate`` by default, or
``return_mean``, ``final_distance_mean``, …). Ranges, repeatable ``--param KEY=SPEC``::

    lr=0.1,0.3,1          grid (every value; crossed with the other grids)
    lr=loguniform:1e-4:1e-2  / uniform:0:1 / randint:1:10 / choice:a,b   sampled, --samples times

With ``--search optuna`` Optuna's TPE sampler (Akiba et al. 2019) proposes the sampled values
from the finished trials (``pip install optuna``); the default is Tune's random search.
``--seeds N`` repeats each configuration over seeds 0..N-1 (a grid over ``seed``), and the report
gives each configuration's mean with its bootstrap interval (:mod:`teachbot.stats`). Ray runs on
loopback only unless ``--address`` names a cluster (:func:`teachbot.experiments.runner.init_ray`).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.extras import require
from teachbot.io import atomic_write_json, atomic_write_text

SAMPLERS = ("loguniform", "uniform", "randint", "choice")


class SweepError(ValueError):
    """A bad --param range; the message names it."""


ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def one_line_cause(text: str) -> str:
    """The cause of a failed trial in one line, from Ray's error text (its traceback's last
    ``SomeError: message`` line), without terminal colour codes."""
    lines = [ANSI.sub("", x).strip() for x in str(text).splitlines() if x.strip()]
    causes = [x for x in lines if re.match(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit)\b", x)]
    line = (causes or lines or ["unknown error"])[-1]
    return line if len(line) <= 300 else line[:297] + "..."


def check_trial_values(env: str, agent: str, base: dict[str, Any], params: list[str]) -> None:
    """Before Ray starts: every key of --set and --param is a trainer field, agent.<field> or
    env.<kwarg>, and every grid value and range end is a valid value for it (SweepError naming it)."""
    from teachbot.config import ConfigError, override
    from teachbot.registry import get
    from teachbot.train import TrainConfig, coerce_env_kwargs, split_sections

    cls: Any = get("agent", agent).factory

    def check(values: dict[str, Any], what: str) -> None:
        trainer, agent_values, env_values = split_sections(dict(values))
        try:
            override(TrainConfig(), {**cls.trainer_defaults, **trainer})
            override(cls.config_cls(), agent_values, prefix="agent.")
            coerce_env_kwargs(env, env_values)
        except ConfigError as e:
            raise SweepError(f"{what}: {e}") from None

    check(base, "--set")
    for p in params:
        key, _, spec = p.partition("=")
        kind, _, rest = spec.partition(":")
        if kind in ("loguniform", "uniform", "randint"):
            ends = rest.split(":")
        else:
            ends = (rest if kind == "choice" else spec).split(",")
        if not key or not any(v.strip() for v in ends):
            raise SweepError(f"--param {p!r}: no values (an empty grid or range)")
        for v in ends:
            if not v.strip():
                raise SweepError(f"--param {p!r}: an empty value in {spec!r}")
            check({**base, key: v.strip()}, f"--param {p!r}")


def _num(s: str) -> Any:
    for conv in (int, float):
        try:
            return conv(s)
        except ValueError:
            pass
    return s


def parse_space(params: list[str], seeds: int) -> tuple[dict[str, Any], bool]:
    """``KEY=SPEC`` strings -> a Ray Tune param space (and whether anything is sampled)."""
    tune = require("ray.tune", "teachbot sweep")
    space: dict[str, Any] = {}
    sampled = False
    for p in params:
        if "=" not in p:
            raise SweepError(f"--param {p!r}: expected KEY=SPEC, e.g. agent.actor_lr=loguniform:1e-4:1e-2")
        key, spec = p.split("=", 1)
        kind, _, rest = spec.partition(":")
        try:
            if kind in SAMPLERS:
                sampled = True
                if kind == "choice":
                    space[key] = tune.choice([_num(v) for v in rest.split(",")])
                    continue
                lo, hi = (float(v) for v in rest.split(":"))
                if not lo < hi:
                    raise SweepError(f"--param {p!r}: needs low < high")
                if kind == "loguniform":
                    space[key] = tune.loguniform(lo, hi)
                elif kind == "uniform":
                    space[key] = tune.uniform(lo, hi)
                else:
                    space[key] = tune.randint(int(lo), int(hi))
            else:
                space[key] = tune.grid_search([_num(v) for v in spec.split(",")])
        except ValueError as exc:
            if isinstance(exc, SweepError):
                raise
            raise SweepError(f"--param {p!r}: {exc}") from exc
    if seeds > 1:
        space["seed"] = tune.grid_search(list(range(seeds)))
    return space, sampled


def _trial(config: dict[str, Any], env: str, agent: str, base: dict[str, Any], out: str, metric: str) -> None:
    import torch
    from ray import tune

    from teachbot.train import Trainer

    torch.set_num_threads(1)  # one core per trial; parallelism comes from Ray
    ctx = tune.get_context()
    d = Path(out) / "trials" / ctx.get_trial_name()
    overrides = {**base, **config, "progress": False}
    t = Trainer(env, agent, d, overrides)
    res = t.train()
    figures = sorted(k for k, v in res.items() if isinstance(v, (int, float)))
    tune.report({metric: float(res.get(metric, np.nan)), "run_dir": str(d), "figures": figures})


def run_sweep(
    env: str,
    agent: str,
    params: list[str],
    out: str | Path,
    base: dict[str, Any] | None = None,
    samples: int = 1,
    seeds: int = 1,
    metric: str = "success_rate",
    mode: str = "max",
    workers: int = 2,
    address: str | None = None,
    search: str = "random",
) -> Path:
    """Run the sweep and write ``OUT/report.md``, ``OUT/sweep.json`` and ``OUT/plots/``."""
    from teachbot.experiments.runner import init_ray
    from teachbot.registry import get

    get("agent", agent)  # bad names fail before Ray starts
    if mode not in ("max", "min"):
        raise SweepError(f"--mode {mode!r}: max or min")
    ray = require("ray", "teachbot sweep")
    tune = require("ray.tune", "teachbot sweep")
    space, sampled = parse_space(params, seeds)
    check_trial_values(env, agent, base or {}, params)  # before Ray starts and before any folder
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    alg = None
    if search == "optuna":
        if not sampled:
            raise SweepError(
                "--search optuna needs at least one sampled --param (loguniform:, uniform:, ...)"
            )
        require("optuna", "--search optuna")
        from ray.tune.search.optuna import OptunaSearch

        alg = OptunaSearch(seed=0)
    elif search != "random":
        raise SweepError(f"--search {search!r}: random or optuna")
    started = not ray.is_initialized()
    if started:
        init_ray(address, workers)
    try:
        fn = tune.with_parameters(_trial, env=env, agent=agent, base=base or {}, out=str(out), metric=metric)
        tuner = tune.Tuner(
            tune.with_resources(fn, {"cpu": 1}),
            param_space=space,
            tune_config=tune.TuneConfig(
                metric=metric,
                mode=mode,
                num_samples=samples,
                search_alg=alg,
                max_concurrent_trials=workers if address is None else None,
            ),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=1),
        )
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    rows = []
    for r in grid:
        if r.error:
            rows.append({"config": r.config, metric: None, "error": one_line_cause(str(r.error))})
            continue
        value = r.metrics.get(metric)
        row = {"config": r.config, metric: value, "run_dir": r.metrics.get("run_dir")}
        if value is None or not np.isfinite(value):
            known = r.metrics.get("figures") or []
            if known and metric not in known:
                row["error"] = (
                    f"--metric {metric!r} is not a final-evaluation figure (known: {', '.join(known)})"
                )
            else:
                row["error"] = f"the final evaluation's {metric} is not a finite number ({value})"
            row[metric] = None
        rows.append(row)
    meta = {"env": env, "agent": agent, "params": params, "base": base or {}, "samples": samples}
    meta.update({"seeds": seeds, "metric": metric, "mode": mode, "search": search})
    atomic_write_json(out / "sweep.json", {**meta, "trials": rows})
    return write_sweep_report(out)


def failed_trials(out: str | Path) -> tuple[int, int, str | None]:
    """(failed, total, first cause) of a finished sweep (its sweep.json)."""
    d = json.loads((Path(out) / "sweep.json").read_text())
    errs = [t["error"] for t in d["trials"] if t.get("error")]
    return len(errs), len(d["trials"]), errs[0] if errs else None


def write_sweep_report(out: str | Path) -> Path:
    """report.md: every trial, configurations ranked by the metric's mean over seeds, one plot per param."""
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig
    from teachbot.stats import interval

    out = Path(out)
    d = json.loads((out / "sweep.json").read_text())
    metric, trials = d["metric"], d["trials"]
    keys = sorted({k for t in trials for k in t["config"] if k != "seed"})
    groups: dict[str, list[float]] = {}
    for t in trials:
        cfg = tuple((k, t["config"].get(k)) for k in keys)
        groups.setdefault(json.dumps(cfg), []).append(np.nan if t[metric] is None else t[metric])
    ranked = sorted(
        ((json.loads(c), interval(np.asarray(v, float))) for c, v in groups.items()),
        key=lambda cv: -np.nan_to_num(cv[1].estimate, nan=-np.inf) * (1 if d["mode"] == "max" else -1),
    )
    lines = [
        f"# Sweep: {d['agent']} on {d['env']}",
        "",
        f"Metric: final evaluation `{metric}` ({d['mode']}); search: {d['search']}; "
        f"{len(trials)} trials ({d['samples']} sample(s) × grid × {d['seeds']} seed(s)). "
        f"Fixed settings: `{json.dumps(d['base'])}`. Ranges: `{' '.join(d['params'])}`.",
        "",
        "## Configurations, best first",
        "",
        f"{metric}: mean [95 % bootstrap interval] over the n trials of each configuration (its seeds; a"
        " sampled configuration drawn twice counts twice).",
        "",
        "| rank | " + " | ".join(keys) + f" | {metric} |",
        "|---|" + "---|" * (len(keys) + 1),
    ]
    for i, (cfg, iv) in enumerate(ranked, 1):
        vals = [f"{v:.4g}" if isinstance(v, float) else str(v) for _, v in cfg]
        lines.append(f"| {i} | " + " | ".join(vals) + f" | {iv.fmt(3)} |")
    errs = [t for t in trials if t.get("error")]
    if errs:
        causes = "; ".join(f"`{ANSI.sub('', t['error'])}`" for t in errs[:5])
        lines += ["", f"{len(errs)} of {len(trials)} trial(s) failed: {causes}"]
    (out / "plots").mkdir(exist_ok=True)
    for k in keys:
        xs = [t["config"].get(k) for t in trials if t[metric] is not None]
        ys = [t[metric] for t in trials if t[metric] is not None]
        if not xs or not all(isinstance(x, (int, float)) for x in xs):
            continue
        fig, ax = plt.subplots(figsize=(5, 3.4))
        ax.scatter(xs, ys, color="C0", label="one trial (seed)")
        if min(xs) > 0 and max(xs) / min(xs) > 20:
            ax.set_xscale("log")
        ax.set_xlabel(k)
        ax.set_ylabel(f"final {metric}")
        ax.set_title(f"sweep: {metric} vs {k}", fontsize=10)
        ax.legend(fontsize=8)
        name = f"sweep_{k.replace('.', '_')}.png"
        savefig(fig, out / "plots" / name)
        lines += ["", f"![{metric} vs {k}](plots/{name})"]
    lines += ["", "Each trial is a run folder under `trials/` (config.json, eval.csv, report.md)."]
    return atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
