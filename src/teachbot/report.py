"""``teachbot report``: (re)draw a run's plots and write its report.md from its CSVs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from teachbot.io import atomic_write_text
from teachbot.rundir import RunDir


def _col(rows: list[dict[str, str]], key: str) -> np.ndarray:
    """A column as floats; an empty or damaged value is NaN (a gap in the plot, not a failure)."""
    return np.array([_f(r, key) for r in rows])


def _f(row: dict[str, str], key: str) -> float:
    try:
        return float(row.get(key, ""))
    except (TypeError, ValueError):
        return float("nan")


def _cm(v: float, unit: str = "") -> str:
    return f"{100 * v:.2f}{unit}" if np.isfinite(v) else "–"


def _training_wall_s(run: RunDir) -> float | None:
    """Wall seconds from the run's start (config.json, written when training starts) to its last
    episode row: training and its evaluations, read from the files' times (a resumed run counts
    from its resumption)."""
    try:
        t0 = (run.path / "config.json").stat().st_mtime
        t1 = max(
            (run.path / f"{n}.csv").stat().st_mtime
            for n in ("episodes", "eval")
            if (run.path / f"{n}.csv").is_file()
        )
    except (OSError, ValueError):
        return None
    return max(t1 - t0, 0.0)


def _result_lines(run: RunDir, cfg: dict, eps: list[dict[str, str]], evs: list[dict[str, str]]) -> list[str]:
    """The first screen: what the run achieved, how long it took, where the pictures are."""
    lines: list[str] = []
    radius = cfg.get("env_kwargs", {}).get("distance_threshold")
    if evs:
        last = evs[-1]
        n = cfg.get("trainer", {}).get("eval_episodes", "")
        succ = _f(last, "success_rate")
        within = f" (tool within {100 * float(radius):g} cm of the goal at the end)" if radius else ""
        lines += [
            f"**Final evaluation** ({n} episodes without exploration, at step {last['step']}):",
            "",
            "| success | mean final distance | worst final distance | mean return |",
            "|---|---|---|---|",
        ]
        mean_d, max_d = (_cm(_f(last, k), " cm") for k in ("final_distance_mean", "final_distance_max"))
        lines.append(f"| {succ:.2f}{within} | {mean_d} | {max_d} | {_f(last, 'return_mean'):.2f} |")
        lines.append("")
    wall = _training_wall_s(run)
    if eps:
        steps = [v for v in (_f(r, "step") for r in eps) if np.isfinite(v)]  # a damaged row: skipped
        n_eps = len(eps)
        took = f" in {wall:.0f} s wall time, with the evaluations" if wall is not None else ""
        done = (
            f"{int(max(steps))} env steps"
            if steps
            else "env steps unknown (episodes.csv has no step numbers)"
        )
        lines += [f"**Training**: {done} ({n_eps} episodes){took}.", ""]
    return lines


def _media_lines(path: Path) -> list[str]:
    """The first evaluation filmstrip (and its video) for the first screen."""
    vdir = path / "videos"
    strips = sorted(vdir.glob("*_filmstrip.png")) if vdir.is_dir() else []
    if not strips:
        return []
    st = strips[-1]  # the latest evaluation's
    mp4 = st.with_name(st.name.removesuffix("_filmstrip.png") + ".mp4")
    rel = st.relative_to(path).as_posix()
    link = f" ([video]({mp4.relative_to(path).as_posix()}))" if mp4.is_file() else ""
    return [f"![evaluation episode]({rel})", "", f"An evaluation episode{link}.", ""]


def write_run_report(path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    run = RunDir(path, create=False)
    cfg = run.read_config()
    eps, evs = run.csv("episodes").rows(), run.csv("eval").rows()
    lines = [f"# Run report: {cfg['agent']} on {cfg['env']}", ""]
    lines += _result_lines(run, cfg, eps, evs)
    if eps:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        s = _col(eps, "step")
        ret = _col(eps, "return")
        few = len(ret) < 40
        axes[0].plot(
            s, ret, "o-" if few else "-", alpha=0.5 if few else 0.3, color="C0", label="episode return"
        )
        win = min(20, max(2, len(ret) // 3))
        if len(ret) >= 2 * win:
            smooth = np.convolve(ret, np.full(win, 1.0 / win), mode="valid")
            axes[0].plot(s[win - 1 :], smooth, color="C1", label=f"mean of {win}")
        axes[0].set(xlabel="env steps", ylabel="return", title="training episodes")
        axes[0].legend()
        if evs:
            es = _col(evs, "step")
            sr = _col(evs, "success_rate")
            tsucc = _col(eps, "success")
            if np.isfinite(sr).any():
                if np.isfinite(tsucc).all() and len(tsucc) >= 2 * win:
                    roll = np.convolve(tsucc, np.full(win, 1.0 / win), mode="valid")
                    axes[1].plot(
                        s[win - 1 :], roll, color="C0", alpha=0.6, label=f"training episodes (mean of {win})"
                    )
                axes[1].plot(es, sr, "*-", color="C2", markersize=12, zorder=5, label="evaluation success")
                axes[1].set(ylabel="success rate", ylim=(-0.05, 1.05))
                fd = _col(evs, "final_distance_mean")
                if np.isfinite(fd).any():
                    ax2 = axes[1].twinx()
                    ax2.plot(
                        es, 100 * fd, "s--", color="C3", alpha=0.7, label="evaluation: mean final distance"
                    )
                    ax2.set(ylabel="mean final distance [cm]", ylim=(0, None))
                    h1, l1 = axes[1].get_legend_handles_labels()
                    h2, l2 = ax2.get_legend_handles_labels()
                    # one legend for both, on the success axes (drawn above the twin, so it is not hidden)
                    axes[1].legend(h1 + h2, l1 + l2, loc="lower right", fontsize=8)
                    axes[1].set_zorder(ax2.get_zorder() + 1)
                    axes[1].patch.set_visible(False)
            else:
                axes[1].plot(es, _col(evs, "return_mean"), "o-", color="C2", label="mean return")
                axes[1].set(ylabel="return")
            axes[1].set(xlabel="env steps", title="success (evaluation: no exploration)")
            if not axes[1].get_figure().axes[2:]:  # no distance axis: its own legend
                axes[1].legend(loc="lower right", fontsize=8)
        savefig(fig, run.plots / "learning_curve.png")
        lines += ["![learning curve](plots/learning_curve.png)", ""]
    lines += _media_lines(run.path)
    lines += ["## Settings", "", "| setting | value |", "|---|---|"]
    for k, v in {
        "env": cfg["env"],
        "agent": cfg["agent"],
        "env kwargs": cfg["env_kwargs"],
        "agent overrides": cfg["agent_overrides"],
        "steps": cfg["trainer"]["steps"],
        "seed": cfg["trainer"]["seed"],
        "HER": cfg["trainer"]["her_strategy"],
    }.items():
        lines.append(f"| {k} | `{json.dumps(v) if not isinstance(v, str) else v}` |")
    lines.append("")
    if eps:
        lines.append(
            f"Training: {len(eps)} episodes, {int(np.nanmax(s)) if np.isfinite(s).any() else '?'} env steps, "
            f"last-20 mean return {np.nanmean(ret[-20:]) if np.isfinite(ret[-20:]).any() else float('nan'):.3f}."
        )
    if evs:
        last = evs[-1]
        lines += [
            "",
            "## Evaluations",
            "",
            "| step | success rate | return mean | return std | mean final distance [cm] | worst [cm] |",
            "|---|---|---|---|---|---|",
        ]
        for r in evs:
            mean_cm, worst_cm = (_cm(_f(r, k)) for k in ("final_distance_mean", "final_distance_max"))
            lines.append(
                f"| {r['step']} | {r.get('success_rate', '')} | {r.get('return_mean', '')} | {r.get('return_std', '')} "
                f"| {mean_cm} | {worst_cm} |"
            )
        lines += [
            "",
            f"Final evaluation at step {last['step']}: success rate {last.get('success_rate', 'n/a')}, "
            f"mean return {last.get('return_mean', 'n/a')}.",
        ]
    lines += _saved_outputs(run.path)
    return atomic_write_text(run.path / "report.md", "\n".join(lines) + "\n")


def _saved_outputs(path: Path) -> list[str]:
    """Links to what ``teachbot eval`` and the trainer's eval videos wrote into the run."""
    lines: list[str] = []
    evals = sorted(path.glob("eval_*.json"))
    if evals:
        lines += [
            "",
            "## Saved evaluations (`teachbot eval`)",
            "",
            "| file | env | episodes | success rate | plot |",
        ]
        lines.append("|---|---|---|---|---|")
        for f in evals:
            try:
                d = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            png = f"plots/{f.stem}.png"
            plot = f"[png]({png})" if (path / png).is_file() else "–"
            n = d.get("episodes_done", d.get("episodes"))
            lines.append(
                f"| [{f.name}]({f.name}) | {d.get('env')} | {n} | {d.get('success_rate')} | {plot} |"
            )
    vids = sorted((path / "videos").glob("*.mp4")) if (path / "videos").is_dir() else []
    strips = sorted((path / "videos").glob("*_filmstrip.png")) if (path / "videos").is_dir() else []
    if vids or strips:
        lines += ["", "## Episode videos", ""]
        lines.append("H.264 mp4 (plays in a browser); the filmstrip beside each shows it where video cannot.")
        lines.append("")
        for st in strips:
            mp4 = st.with_name(st.name.removesuffix("_filmstrip.png") + ".mp4")
            rel = mp4.relative_to(path).as_posix()
            link = f"[{mp4.name}]({rel})" if mp4.is_file() else f"{mp4.name} (not written: no PyAV)"
            lines += [f"- {link}", "", f"  ![{st.stem}]({st.relative_to(path).as_posix()})", ""]
    return lines
