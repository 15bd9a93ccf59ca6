"""Benchmark (issues 5, 12): is the learned reward r(x) = -||y(x) - y(x_goal)||^2 good for a learner?

For each perception approach: train on the default demo set (15 sim-arm demos x 100 frames, seed 0,
64x64; the last 5 by name held out inside training), then score it (``teachbot perception score``):

* ``poses``: 1,000 random reachable poses (pose seed 12) rendered by the same camera: Spearman of
  r(x) with -||tool(x) - goal|| and the fraction of correctly ordered pose pairs within 5 cm of the
  goal, trained vs untrained network;
* ``videos``: Spearman of the reward with the frame index on 5 held-out demos made with another
  seed of starts (seed 1), mean and minimum;
* both again on a *randomized* held-out set (make-demos --randomize, randomization seeds 21 for the
  demos and 12 for the poses: colours, light, camera jitter, distractors), and the drop.

Approaches (``--approaches``, comma-separated; all by default):

* ``tcn``: the TCN of Teaching Real Robots, small CNN base trained from scratch (the previous default);
* ``tcn_e8_raw``: the same with E = 8 and no L2 normalisation (lower-dimensional, unnormalised latent);
* ``tcn_rand``: the seed's TCN on the clean + randomized demo sets (30 videos, augmentation by data);
* ``kp_linear``: the shipped keypoint base pre-trained on teachbot's own randomized renders
  (``perception pretrain``), frozen, plus one linear layer (E = 16, unnormalised) trained by TCN;
* ``kp_pose``: the pre-trained base's own 9-value arm-pose layer as the embedding (nothing trained).

Round 3 (pre-registered in ``docs/prereg/issue12_perception_round3.md``; hyperparameters chosen on
the tuning data named there, never on the held-out sets):

* ``kp_pose_codec``: ``kp_pose`` on a base re-pre-trained with the codec augmentation
  (``perception pretrain --set codec=0.5``, shipped as ``weights/arm_keypoints_codec.safetensors``);
* ``kp_pose_ft``: the shipped base's pose layer fine-tuned by TCN with a pose-regression anchor on
  2,000 pre-trainer renders (``head=pose_ft``);
* ``kp_combo``: r = -(||pose - pose_g||^2 + lambda ||lin - lin_g||^2), lin = ``kp_linear``'s layer
  (``head=pose_linear``); ``kp_combo_codec``: the same on the codec base.

    python benchmarks/bench_perception.py --approaches kp_pose,kp_pose_codec,kp_pose_ft,kp_combo \
        --results perception_score_round3.json     # round 3 -> results/perception_score_round3.json

    python benchmarks/bench_perception.py                  # all approaches -> results/perception.json
    python benchmarks/bench_perception.py --smoke          # CI: 3 short demos, 30 poses, 20 steps

Records process CPU time of training and the load average (the machine is shared: wall times are
upper bounds of what an idle core gives).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from teachbot.io import atomic_write_json
from teachbot.perception.demos import Randomization, make_demos
from teachbot.perception.model import EmbeddingConfig
from teachbot.perception.pipeline import train_from_videos
from teachbot.perception.score import evaluate_model
from teachbot.perception.tcn import TCNConfig

KP = EmbeddingConfig(base="arm", head="linear", embedding_dim=16, normalize=False)
CODEC_WEIGHTS = "codec"  # the shipped weights/arm_keypoints_codec.safetensors
# round 3 hyperparameters, chosen on the tuning data only (docs/prereg/issue12_perception_round3.md)
# (benchmarks/results/perception_score_round3_tuning.json: the largest tuning margin of each grid)
FT_ALPHA, FT_ANCHOR = 0.02, 1.0
COMBO_LAMBDA, COMBO_LAMBDA_CODEC = 0.3, 0.1
COMBO = replace(KP, head="pose_linear", embedding_dim=25)
APPROACHES: dict[str, tuple[EmbeddingConfig, str]] = {
    "tcn": (EmbeddingConfig(), "demos"),
    "tcn_e8_raw": (EmbeddingConfig(embedding_dim=8, normalize=False), "demos"),
    "tcn_rand": (EmbeddingConfig(), "demos_both"),
    "kp_linear": (KP, "demos"),
    "kp_pose": (replace(KP, head="pose", embedding_dim=9), "demos"),
    "kp_pose_codec": (replace(KP, head="pose", embedding_dim=9, base_weights=CODEC_WEIGHTS), "demos"),
    "kp_pose_ft": (replace(KP, head="pose_ft", embedding_dim=9), "demos"),
    "kp_combo": (replace(COMBO, linear_weight=COMBO_LAMBDA), "demos"),
    "kp_combo_codec": (replace(COMBO, linear_weight=COMBO_LAMBDA_CODEC, base_weights=CODEC_WEIGHTS), "demos"),
}
#: TCN settings that differ from TCNConfig's defaults, per approach
TCN_SETTINGS: dict[str, dict[str, float]] = {"kp_pose_ft": {"alpha": FT_ALPHA, "anchor_weight": FT_ANCHOR}}


def datasets(out: Path, smoke: bool) -> dict[str, Path]:
    n, frames, n_ho = (3, 36, 2) if smoke else (15, 100, 5)
    r = Randomization()
    sets = {
        "demos": dict(n=n, seed=0),
        "heldout": dict(n=n_ho, seed=1),
        "heldout_rand": dict(n=n_ho, seed=1, randomize=r, randomize_seed=21),
        "demos_rand": dict(n=n, seed=0, randomize=r, randomize_seed=20),
    }
    paths = {}
    for name, kw in sets.items():
        d = out / name
        if not (d / "demos.json").is_file():
            make_demos(d, frames=frames, size=64, progress=False, **kw)  # type: ignore[arg-type]
        paths[name] = d
    both = out / "demos_both"  # clean + randomized training videos side by side (links)
    both.mkdir(parents=True, exist_ok=True)
    for src, tag in ((paths["demos"], "c"), (paths["demos_rand"], "r")):
        for f in sorted(src.glob("demo_*")):
            link = both / f"{tag}_{f.name}"
            if not link.exists():
                link.symlink_to(f.resolve())
    paths["demos_both"] = both
    return paths


def run_approach(
    name: str, paths: dict[str, Path], out: Path, steps: int, n_poses: int, reuse: bool
) -> dict[str, Any]:
    emb, train_set = APPROACHES[name]
    model = out / name / "model.pt"
    extra = dict(TCN_SETTINGS.get(name, {}))
    if n_poses < 1000 and "anchor_weight" in extra:
        extra["anchor_poses"] = 30  # smoke: a few anchor renders
    tcn = TCNConfig(steps=steps, **extra)  # type: ignore[arg-type]
    if reuse and model.is_file():
        import json

        m = json.loads((out / name / "metrics.json").read_text())
    else:
        m = train_from_videos(paths[train_set], out / name, emb, tcn, holdout=5 if n_poses >= 1000 else 1,
                              model_path=model, progress=False)  # fmt: skip
    clean = evaluate_model(
        model, paths["heldout"], n_poses, 12, None, out / "poses_clean.npz", progress=False
    )
    rand = evaluate_model(
        model, paths["heldout_rand"], n_poses, 12, Randomization(), out / "poses_rand.npz", progress=False
    )
    res = {
        "train_set": train_set,
        "train_cpu_seconds": m["train_cpu_seconds"] + m.get("anchor_render_cpu_seconds", 0.0),
        "anchor_render_cpu_seconds": m.get("anchor_render_cpu_seconds", 0.0),
        "clean": clean,
        "randomized": rand,
    }
    res["drop"] = {
        "poses_spearman": clean["poses"]["trained"]["spearman"] - rand["poses"]["trained"]["spearman"],
        "videos_mean": clean["videos"]["trained"]["mean"] - rand["videos"]["trained"]["mean"],
    }
    return res


def summary_row(name: str, r: dict[str, Any]) -> dict[str, Any]:
    c, z = r["clean"], r["randomized"]
    return {
        "approach": name,
        "poses_trained": c["poses"]["trained"]["spearman"],
        "poses_untrained": c["poses"]["untrained"]["spearman"],
        "near_pairs_trained": c["poses"]["trained"]["near_pairs_correct"],
        "videos_mean": c["videos"]["trained"]["mean"],
        "videos_min": c["videos"]["trained"]["min"],
        "videos_untrained_mean": c["videos"]["untrained"]["mean"],
        "rand_poses_trained": z["poses"]["trained"]["spearman"],
        "rand_videos_mean": z["videos"]["trained"]["mean"],
        "rand_videos_min": z["videos"]["trained"]["min"],
        "train_cpu_seconds": r["train_cpu_seconds"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--out", default="runs/bench_perception")
    p.add_argument("--approaches", default=",".join(APPROACHES))
    p.add_argument("--steps", type=int, default=None, help="TCN steps (default: TCNConfig's)")
    p.add_argument("--reuse", action="store_true", help="score models already trained in --out")
    p.add_argument("--results", default="perception.json", help="file name under benchmarks/results/")
    p.add_argument("--note", default="", help="stored in the results (e.g. the pre-registration commit)")
    args = p.parse_args(argv)
    out = Path(args.out)
    load0, c0, t0 = os.getloadavg(), time.process_time(), time.perf_counter()
    paths = datasets(out, args.smoke)
    steps = args.steps or (20 if args.smoke else TCNConfig().steps)
    n_poses = 30 if args.smoke else 1000
    names = args.approaches.split(",")
    if args.smoke:
        names = [n for n in names if n in ("tcn", "kp_linear", "kp_pose_ft", "kp_combo")]
    res: dict[str, Any] = {
        "what": "poses / videos scores of each perception approach (CPU, 1 torch thread)",
        "note": args.note,
        "tcn_steps": steps,
        "n_poses": n_poses,
        "approaches": {},
    }
    for name in names:
        res["approaches"][name] = run_approach(name, paths, out, steps, n_poses, args.reuse)
        print(summary_row(name, res["approaches"][name]), flush=True)
    res["table"] = [summary_row(n, r) for n, r in res["approaches"].items()]
    res.update(
        loadavg_start=list(load0),
        loadavg_end=list(os.getloadavg()),
        cpu_seconds=time.process_time() - c0,
        wall_seconds=time.perf_counter() - t0,
        cpu_count=os.cpu_count(),
        python=sys.version.split()[0],
    )
    name = "perception_smoke.json" if args.smoke else args.results
    # a smoke run goes beside its run directory, never over the committed results
    atomic_write_json((out if args.smoke else Path(__file__).parent / "results") / name, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
