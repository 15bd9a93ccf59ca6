"""``teachbot report``: (re)draw a run's plots and write its report.md from its CSVs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from teachbot.io import atomic_write_text
from teachbot.rundir import RunDir


def _col(rows: list[dict[str, str]], key: str) -> np.ndarray:
    return np.array([float(r[key]) if r.get(key, "") not in ("", None) else np.nan for r in rows])


def write_run_report(path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig

    run = RunDir(path, create=False)
    cfg = run.read_config()
    eps, evs = run.csv("episodes").rows(), run.csv("eval").rows()
    lines = [f"# Run report: {cfg['agent']} on {cfg['env']}", ""]
    lines += ["| setting | value |", "|---|---|"]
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
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        s = _col(eps, "step")
        ret = _col(eps, "return")
        axes[0].plot(s, ret, alpha=0.3, color="C0", label="episode return")
        if len(ret) >= 5:
            win = min(20, len(ret))
            smooth = np.convolve(ret, np.full(win, 1.0 / win), mode="valid")
            axes[0].plot(s[win - 1 :], smooth, color="C1", label=f"mean of {win}")
        axes[0].set(xlabel="env steps", ylabel="return", title="training episodes")
        axes[0].legend()
        if evs:
            es = _col(evs, "step")
            sr = _col(evs, "success_rate")
            if np.isfinite(sr).any():
                axes[1].plot(es, sr, "o-", color="C2", label="success rate")
                axes[1].set(ylabel="success rate", ylim=(-0.05, 1.05))
            else:
                axes[1].plot(es, _col(evs, "return_mean"), "o-", color="C2", label="mean return")
                axes[1].set(ylabel="return")
            axes[1].set(xlabel="env steps", title="evaluation (no exploration)")
            axes[1].legend()
        savefig(fig, run.plots / "learning_curve.png")
        lines += ["![learning curve](plots/learning_curve.png)", ""]
        lines.append(
            f"Training: {len(eps)} episodes, {int(s[-1])} env steps, last-20 mean return "
            f"{np.mean(ret[-20:]):.3f}."
        )
    if evs:
        last = evs[-1]
        lines += [
            "",
            "## Evaluations",
            "",
            "| step | success rate | return mean | return std |",
            "|---|---|---|---|",
        ]
        for r in evs:
            lines.append(
                f"| {r['step']} | {r.get('success_rate', '')} | {r.get('return_mean', '')} | {r.get('return_std', '')} |"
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
