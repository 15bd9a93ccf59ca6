"""A base network pre-trained by teachbot on its own rendered arm images.

Teaching Real Robots §2.4 freezes a base CNN pre-trained on ImageNet and trains only the layers above it on
the demos. No model hub is reachable here, so the frozen base is pre-trained by teachbot itself,
on domain-randomized renders (Tobin et al. 2017: colours, light, camera jitter, distractors;
:class:`teachbot.perception.demos.Randomization`) of random arm poses, to regress the 3-D
positions of the arm's joints 3, 4 and its tool (:func:`teachbot.robots.arm.kinematics.fk_points`)
through a spatial-softmax keypoint bottleneck (Finn et al. 2016's feature points, here supervised):

    x (3, 64, 64) -> conv 5x5/2 -> conv 3x3/2 -> conv 3x3 -> conv 1x1 (K maps, 16x16)
      -> spatial softmax (K keypoints, 2K coordinates) -> linear -> 9 arm coordinates

``base=arm`` in :class:`~teachbot.perception.model.EmbeddingConfig` loads the conv layers and the
spatial softmax frozen (the keypoints, the "base"); time-contrastive training then learns the
layer above on the user's videos (``head=linear``) or the pre-trained pose layer is kept as the
embedding (``head=pose``). Reproduce the shipped weights (``weights/arm_keypoints.safetensors``)::

    teachbot perception pretrain --out src/teachbot/perception/weights/arm_keypoints.safetensors

(seeded: the poses, their randomization, the init and the batches; the same torch build gives the
same file). Loaded weights-only with ``safetensors``. The second shipped base
(``base_weights=codec``; the mp4v round trip of the renders as augmentation, the same OpenCV build
gives the same frames)::

    teachbot perception pretrain --set codec=0.5 \
        --out src/teachbot/perception/weights/arm_keypoints_codec.safetensors

The third (``base_weights=workspace``): 12,000 poses spread over the whole front workspace
(``coverage=workspace``: every goal region alike, not a fifth of them near the fixed goal), the
tool point's error weighted 4x, a quarter of the renders clean, half through the codec; 6,000
steps (400 CPU-s)::

    teachbot perception pretrain --set coverage=workspace --set poses=12000 --set steps=6000 \
        --set tool_weight=4 --set clean=0.25 --set codec=0.5 \
        --out src/teachbot/perception/weights/arm_keypoints_workspace.safetensors
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from teachbot.config import check, field
from teachbot.devices import resolve_device  # the one device rule (TEACHBOT_DEVICE pins "auto")
from teachbot.interrupt import raise_if_signalled

WEIGHTS = Path(__file__).parent / "weights" / "arm_keypoints.safetensors"
#: the same recipe plus the codec augmentation (``--set codec=0.5``); select it
#: with ``base_weights=codec`` (EmbeddingConfig)
WEIGHTS_CODEC = Path(__file__).parent / "weights" / "arm_keypoints_codec.safetensors"
#: with ``base_weights=workspace``: poses over the whole front workspace, tool weighted 4x (see above)
WEIGHTS_WORKSPACE = Path(__file__).parent / "weights" / "arm_keypoints_workspace.safetensors"
SHIPPED_WEIGHTS = {"default": WEIGHTS, "codec": WEIGHTS_CODEC, "workspace": WEIGHTS_WORKSPACE}


def arm_weights(name: str | Path | None) -> Path:
    """The keypoint weights file of ``base_weights``: None / ``default`` = the shipped base,
    ``codec`` = the shipped codec-augmented base, ``workspace`` = the one pre-trained over the whole
    front workspace, anything else a path."""
    if name is None:
        return WEIGHTS
    return SHIPPED_WEIGHTS.get(str(name), Path(name))


POSE_SCALE = 10.0  # targets in decimetres: O(1) for the MSE


@dataclass(frozen=True)
class PretrainConfig:
    # 8,000 poses x 3,000 steps (4,000 x 1,000 gave less): near-goal pair ordering
    # 0.62 -> 0.73, near-goal rho 0.32 -> 0.61, poses rho 0.902 kept (docs/reproduction/teaching-real-robots.md)
    poses: int = field(8000, "randomized poses rendered for training")
    size: int = field(64, "image size")
    channels: int = field(32, "conv channels")
    keypoints: int = field(64, "size of the pose bottleneck (what head=linear sees)")
    steps: int = field(3000, "Adam steps")
    batch_size: int = field(64, "images per step")
    lr: float = field(3e-3, "Adam learning rate (cosine decay to 0)")
    jitter: float = field(0.2, "colour jitter on top of the rendered randomization")
    # demos come as .mp4 files; the mp4v round trip alone moved the shipped
    # base's held-out videos score from 0.969 / 0.928 (uncompressed) to 0.909 / 0.734
    codec: float = field(
        0.0, "probability that a training image is its mp4v round trip (as make-demos writes videos)"
    )
    coverage: str = field(
        "fixed-goal",
        "which poses: fixed-goal (40 % IK of goals in front, 40 % random joints, 20 % within 5 cm of the "
        "fixed goal: the first shipped bases) | workspace (50 % IK of goals in front, 30 % random joints, "
        "20 % within 8 cm of random goals in front: every goal region alike)",
    )
    tool_weight: float = field(1.0, "weight of the tool point's coordinates in the loss (joints 3 and 4: 1)")
    clean: float = field(0.0, "fraction of training renders with the clean camera (the rest randomized)")
    seed: int = field(0, "seed of poses, randomization, init and batches")
    threads: int = field(1, "torch CPU threads")
    device: str = field("auto", "auto | cpu | cuda")

    def __post_init__(self) -> None:
        check(self.poses >= 10, "poses", self.poses, "must be >= 10")
        check(
            self.coverage in ("fixed-goal", "workspace"),
            "coverage",
            self.coverage,
            "must be fixed-goal or workspace",
        )
        check(self.tool_weight > 0, "tool_weight", self.tool_weight, "must be > 0")
        check(0.0 <= self.clean <= 1.0, "clean", self.clean, "must be in [0, 1]")
        # the keypoint net's dense bottleneck is sized for 64 x 64 frames (stride 16 -> 4 x 4 x C)
        check(self.size == 64, "size", self.size, "must be 64 (the shipped keypoint net's input size)")
        check(self.steps > 0 and self.batch_size > 0, "steps", (self.steps, self.batch_size), "must be > 0")
        check(0.0 <= self.codec <= 1.0, "codec", self.codec, "must be in [0, 1]")


class ArmKeypointNet(nn.Module):
    """Images (B, 3, S, S) in [0, 1] -> a 64-value pose bottleneck (:meth:`keypoints`) -> 9 arm coordinates.

    Conv-BatchNorm-ReLU x 4 (stride 16 overall), flattened, a 64-unit bottleneck, a 2-layer MLP to
    the 9 coordinates. A spatial-softmax keypoint bottleneck (Finn et al. 2016) was tried first and
    did not leave the predict-the-mean plateau within the CPU budget (docs/reproduction/teaching-real-robots.md); BatchNorm
    and a dense bottleneck did. The bottleneck is what ``head=linear`` builds on."""

    def __init__(self, channels: int = 32, keypoints: int = 64):
        super().__init__()
        c = channels

        def block(cin: int, cout: int, k: int, stride: int) -> list[nn.Module]:
            return [nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU()]

        self.features = nn.Sequential(
            *block(3, c // 2, 5, 2), *block(c // 2, c, 3, 2), *block(c, c, 3, 1), *block(c, c, 3, 2)
        )
        self.bottleneck = nn.Sequential(nn.Flatten(), nn.LazyLinear(keypoints), nn.ReLU())
        self.pose = nn.Sequential(nn.Linear(keypoints, 64), nn.ReLU(), nn.Linear(64, 9))
        self.channels, self.n_keypoints = channels, keypoints
        self.keypoints(torch.zeros(1, 3, 64, 64))  # materialise the lazy layer (64x64 inputs)

    def keypoints(self, x: torch.Tensor) -> torch.Tensor:
        return self.bottleneck(self.features(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pose(self.keypoints(x))


def pose_targets(joints: np.ndarray) -> np.ndarray:
    """(N, 4) joint angles -> (N, 9): joint 3, joint 4 and tool positions, in decimetres."""
    from teachbot.robots.arm.kinematics import fk_points

    return (fk_points(joints)[:, 1:].reshape(len(joints), 9) * POSE_SCALE).astype(np.float32)


def codec_roundtrip(frames: np.ndarray, chunk: int = 100) -> np.ndarray:
    """(N, S, S, 3) uint8 -> the same frames after writing them as mp4v videos of ``chunk`` frames
    and reading them back (the compression artefacts of ``make-demos`` videos and phone clips)."""
    import tempfile

    from teachbot.perception.video import read_video, write_video

    out = []
    with tempfile.TemporaryDirectory(prefix="teachbot-codec-") as d:
        for i in range(0, len(frames), chunk):
            path = Path(d) / f"c{i}.mp4"
            write_video(path, frames[i : i + chunk])
            back = read_video(path, None)
            if back.shape != frames[i : i + chunk].shape:
                raise RuntimeError(f"mp4v round trip changed the frames' shape to {back.shape}")
            out.append(back)
    return np.concatenate(out)


def render_dataset(
    cfg: PretrainConfig, progress: bool = True, cache: str | Path | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(frames (N, S, S, 3) uint8, targets (N, 9)): randomized renders of random poses (the pose
    groups of :func:`teachbot.perception.poses.render_poses`, seed 1000 + cfg.seed, disjoint from the
    score's seed 12). ``cache``: an .npz to read them from / write them to."""
    from teachbot.perception.demos import Randomization
    from teachbot.perception.poses import PoseSet, render_poses

    if cache is not None and Path(cache).is_file():
        ps = PoseSet.load(cache)
        if len(ps.tool) == cfg.poses and ps.frames.shape[1] == cfg.size:
            return ps.frames, pose_targets(ps.joints)
    if cfg.coverage == "workspace":
        from teachbot.perception.poses import render_joint_set, sample_workspace_joints

        rng = np.random.default_rng(1000 + cfg.seed)
        ps = render_joint_set(
            sample_workspace_joints(cfg.poses, rng), cfg.size, rng, Randomization(), cfg.clean, progress
        )
    else:
        ps = render_poses(
            cfg.poses, cfg.size, seed=1000 + cfg.seed, randomize=Randomization(), progress=progress
        )
    if cache is not None:
        ps.save(cache)
    return ps.frames, pose_targets(ps.joints)


def pretrain(
    cfg: PretrainConfig,
    out: str | Path = WEIGHTS,
    progress: bool = True,
    cache: str | Path | None = None,
    log_every: int = 0,
) -> dict[str, Any]:
    """Render, train, write ``out`` (.safetensors, config + metrics in its metadata); returns metrics."""
    from safetensors.torch import save_file
    from tqdm import tqdm

    from teachbot.perception.triplets import augment, to_tensor

    torch.set_num_threads(cfg.threads)
    dev = resolve_device(cfg.device)
    c0, t0 = time.process_time(), time.perf_counter()
    frames, targets = render_dataset(cfg, progress, cache)
    n_val = max(1, len(frames) // 10)
    x_all, y_all = to_tensor(frames), torch.from_numpy(targets)
    xv, yv = x_all[:n_val].to(dev), y_all[:n_val].to(dev)
    xt, yt = x_all[n_val:], y_all[n_val:]
    xc = xcv = None
    if cfg.codec > 0:
        xc_all = to_tensor(codec_roundtrip(frames))
        xcv, xc = xc_all[:n_val].to(dev), xc_all[n_val:]
    torch.manual_seed(cfg.seed)
    net = ArmKeypointNet(cfg.channels, cfg.keypoints).to(dev)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    gen = torch.Generator().manual_seed(cfg.seed)
    weight = torch.tensor([1.0] * 6 + [cfg.tool_weight] * 3, device=dev)  # joint 3, joint 4, tool
    losses = []
    for step in tqdm(range(cfg.steps), disable=not progress, desc="pretraining keypoints", mininterval=1):
        raise_if_signalled()  # a Ctrl-C whose first raise a finalizer swallowed
        idx = torch.randint(len(xt), (cfg.batch_size,), generator=gen)
        x = xt[idx]
        if xc is not None:  # per image: the codec's round trip with probability cfg.codec
            use = torch.rand(cfg.batch_size, generator=gen) < cfg.codec
            x = torch.where(use[:, None, None, None], xc[idx], x)
        x = augment(x, gen, cfg.jitter, 0.0).to(dev)
        loss = (((net(x) - yt[idx].to(dev)) ** 2) * weight).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
        if log_every and step % log_every == 0:
            print(f"step {step} loss {np.mean(losses[-log_every:]):.4f}", flush=True)
    net.eval()
    with torch.no_grad():
        err = (net(xv) - yv).reshape(-1, 3, 3).norm(dim=-1) / POSE_SCALE  # [m] per point
        err_c = None if xcv is None else (net(xcv) - yv).reshape(-1, 3, 3).norm(dim=-1) / POSE_SCALE
    metrics = {
        "val_error_m_joint3_joint4_tool": err.mean(0).tolist(),
        "val_tool_error_m_median": float(err[:, 2].median()),
        "val_tool_error_m_median_codec": None if err_c is None else float(err_c[:, 2].median()),
        "final_train_mse": float(np.mean(losses[-50:])),
        "cpu_seconds": time.process_time() - c0,
        "wall_seconds": time.perf_counter() - t0,
        "loadavg": list(os.getloadavg()),
        "device": str(dev),
    }
    sd = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    save_file(sd, str(out), metadata={"config": json.dumps(asdict(cfg)), "metrics": json.dumps(metrics)})
    return metrics


def load_keypoint_net(path: str | Path = WEIGHTS) -> ArmKeypointNet:
    """The pre-trained keypoint net from a .safetensors file (weights only, no code), eval mode."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(
            f"keypoint weights {str(p)!r} do not exist (make them: teachbot perception pretrain --out {p})"
        )
    with safe_open(str(p), framework="pt") as f:
        meta = f.metadata() or {}
    cfg = json.loads(meta.get("config", "{}"))
    net = ArmKeypointNet(int(cfg.get("channels", 32)), int(cfg.get("keypoints", 64)))
    net.load_state_dict(load_file(str(p)))
    return net.eval()
