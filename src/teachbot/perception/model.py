"""The embedding model of Teaching Real Robots §2.4 (Fig. 4): base CNN -> two conv layers -> spatial softmax
-> fully connected layer -> embedding y_e = f_theta(x) in R^E (E = 32 by default).

Two bases:

* ``small`` (default): a two-layer CNN trained with the rest. Needs no download. Departure from
  the seed, which freezes an ImageNet Inception: no model hub is reachable at run time here, and
  a 64x64 CPU model trained from scratch is enough for single-scene demos.
* ``arm``: frozen spatial-softmax keypoints pre-trained by teachbot on its own randomized renders
  (:mod:`teachbot.perception.pretrain`, shipped ``weights/arm_keypoints.safetensors``); the head is
  ``linear`` (an FC layer trained by TCN on the user's videos), ``pose`` (the pre-trained 9-value
  arm-pose layer itself: nothing is trained on the videos), ``pose_ft`` (that pose layer
  fine-tuned by TCN on the videos with a pose-regression anchor on rendered random poses) or ``pose_linear`` (the combined reward: the pose layer's 9 values beside
  sqrt(linear_weight) times a linear layer trained by TCN exactly as ``linear``, so
  r = -(||pose - pose_g||^2 + lambda ||lin - lin_g||^2); embedding_dim = 9 + the linear size).
* ``resnet18``: the seed's frozen pretrained base, with torchvision's ResNet-18 layout (conv1,
  bn1, layer1, layer2) cut after ``layer2`` (a middle layer, stride 8, 128 channels), loaded from a
  weights file the user points to (``.safetensors`` or a ``torch.save``'d state dict, read with
  ``weights_only=True``; torchvision's own ``resnet18`` state dict keys load as they are). It is
  frozen (``requires_grad=False``, kept in eval mode); inputs get ImageNet normalisation.
  Inception-v3 is not offered: torchvision cannot be installed beside this torch, and a ResNet
  trunk is what the issue allows instead.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import torch
from torch import nn

from teachbot.config import check, field

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
FORMAT = "teachbot-tcn"


@dataclass(frozen=True)
class EmbeddingConfig:
    base: Literal["small", "resnet18", "arm"] = field(
        "small",
        "base CNN: small (trained, no download), resnet18 (frozen, from --weights) or arm "
        "(frozen keypoints pre-trained on teachbot's own randomized renders, shipped)",
    )
    base_weights: str | None = field(
        None,
        "resnet18: path of a .safetensors / .pt state dict (torchvision key names); "
        "arm: a `perception pretrain` .safetensors, `codec` (the shipped codec-augmented base) or "
        "`workspace` (the shipped base pre-trained over the whole front workspace); default: the shipped base",
    )
    head: Literal["conv", "linear", "pose", "pose_ft", "pose_linear"] = field(
        "conv",
        "conv: 2 conv + spatial softmax + FC (Teaching Real Robots, Fig. 4); linear: FC on the arm base's "
        "keypoints (trained by TCN); pose: the arm base's pre-trained 9-value pose layer (nothing trained); "
        "pose_ft: that pose layer fine-tuned by TCN with a pose anchor (tcn anchor_weight); "
        "pose_linear: the pose layer beside sqrt(linear_weight) x a TCN-trained linear layer",
    )
    image_size: int = field(64, "input images are resized to image_size x image_size")
    embedding_dim: int = field(32, "E: size of the embedding y_e")
    channels: int = field(32, "channels of the small base and of the first added conv layer")
    keypoints: int = field(16, "channels of the second added conv layer = spatial-softmax keypoints")
    normalize: bool = field(True, "L2-normalise the embedding (as TCN does; bounds the reward to [-4, 0])")
    linear_weight: float = field(
        0.1, "head=pose_linear: lambda, the weight of the linear part's squared distance in the reward"
    )
    joint_weight: float = field(
        1.0,
        "pose heads: weight of the joint 3 and joint 4 points in the pose part's squared distance "
        "(the tool point's weight is 1; 0: the tool point alone)",
    )

    def __post_init__(self) -> None:
        check(self.image_size >= 16, "image_size", self.image_size, "must be >= 16")
        check(self.embedding_dim > 0, "embedding_dim", self.embedding_dim, "must be > 0")
        check(
            self.channels > 0 and self.keypoints > 0,
            "channels",
            (self.channels, self.keypoints),
            "must be > 0",
        )
        check(
            self.base != "arm" or self.image_size == 64,
            "image_size",
            self.image_size,
            "the pre-trained arm base was trained on 64x64 images: use image_size=64",
        )
        check(
            self.head == "conv" or self.base == "arm",
            "head",
            self.head,
            "heads linear and pose need base=arm (they sit on its keypoints)",
        )
        check(
            self.head not in ("pose", "pose_ft") or self.embedding_dim == 9,
            "embedding_dim",
            self.embedding_dim,
            f"head={self.head} gives the 9 pre-trained arm coordinates: set embedding_dim=9",
        )
        check(
            self.head != "pose_linear" or self.embedding_dim > 9,
            "embedding_dim",
            self.embedding_dim,
            "head=pose_linear: embedding_dim = 9 (pose) + the linear part's size, so it must be > 9",
        )
        check(
            self.head != "pose_linear" or not self.normalize,
            "normalize",
            self.normalize,
            "head=pose_linear adds squared distances of two parts: set normalize=false",
        )
        check(self.linear_weight >= 0, "linear_weight", self.linear_weight, "must be >= 0")
        check(self.joint_weight >= 0, "joint_weight", self.joint_weight, "must be >= 0")
        check(
            self.base != "resnet18" or self.base_weights is not None,
            "base_weights",
            self.base_weights,
            "the resnet18 base needs a weights file (there is no model hub here)",
        )


class SpatialSoftmax(nn.Module):
    """Softmax over the H*W positions of each channel, then the expected (x, y) image coordinates.

    (B, C, H, W) -> (B, 2C): for channel c, p_c(i, j) = softmax_ij(f_c(i, j) / T) and the output is
    (sum_ij p_c(i,j) x_j, sum_ij p_c(i,j) y_i) with x, y in [-1, 1] (left/top = -1). The
    temperature T is learned (log-parametrised), as in Levine et al.'s deep spatial autoencoders.
    """

    def __init__(self, learn_temperature: bool = True, temperature: float = 1.0):
        super().__init__()
        t = torch.tensor(float(temperature)).log()
        self.log_temperature = nn.Parameter(t, requires_grad=learn_temperature)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        b, c, h, w = f.shape
        p = torch.softmax(f.reshape(b, c, h * w) / self.log_temperature.exp(), dim=-1).reshape(b, c, h, w)
        xs = torch.linspace(-1.0, 1.0, w, dtype=f.dtype, device=f.device)
        ys = torch.linspace(-1.0, 1.0, h, dtype=f.dtype, device=f.device)
        ex = (p.sum(dim=2) * xs).sum(dim=-1)  # marginal over rows, then E[x]
        ey = (p.sum(dim=3) * ys).sum(dim=-1)
        return torch.stack([ex, ey], dim=-1).reshape(b, 2 * c)


class SmallBase(nn.Module):
    """The default trainable base: two strided conv layers (stride 4 overall)."""

    out_stride = 4

    def __init__(self, channels: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, channels, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=2, padding=1),
            nn.ReLU(),
        )
        self.out_channels = channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class BasicBlock(nn.Module):
    """torchvision's ResNet BasicBlock (same attribute names, so its state dict keys load)."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module | None = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(y)) + idt)


class ResNet18Trunk(nn.Module):
    """ResNet-18 up to ``layer2`` (stride 8, 128 channels), frozen; torchvision key names."""

    out_stride = 8
    out_channels = 128

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = nn.Sequential(BasicBlock(64, 64, 1), BasicBlock(64, 64, 1))
        self.layer2 = nn.Sequential(BasicBlock(64, 128, 2), BasicBlock(128, 128, 1))
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(IMAGENET_STD).reshape(1, 3, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std  # ImageNet normalisation: the trunk was trained on it
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer2(self.layer1(x))

    def train(self, mode: bool = True) -> ResNet18Trunk:
        return super().train(False)  # frozen: BatchNorm keeps its ImageNet statistics

    def freeze(self) -> None:
        for p in self.parameters():
            p.requires_grad_(False)


def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """A state dict from ``.safetensors`` or a weights-only torch file (no code runs)."""
    from teachbot.io import load_torch

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"base weights file {str(p)!r} does not exist")
    if p.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(p))
    sd = load_torch(p)
    if isinstance(sd, dict) and "state_dict" in sd and isinstance(sd["state_dict"], dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict):
        raise ValueError(f"base weights file {str(p)!r} does not hold a state dict")
    return sd


def load_trunk(path: str | Path) -> ResNet18Trunk:
    """Build the frozen ResNet-18 trunk from a user's weights file (keys after layer2 are ignored)."""
    trunk = ResNet18Trunk()
    sd = read_state_dict(path)
    sd = {k.removeprefix("module."): v for k, v in sd.items()}
    wanted = {k for k in trunk.state_dict() if k not in ("mean", "std")}
    missing = sorted(wanted - set(sd))
    if missing:
        raise ValueError(
            f"base weights file {str(path)!r} lacks {len(missing)} ResNet-18 trunk tensors, e.g. {missing[:3]}"
        )
    trunk.load_state_dict({k: sd[k] for k in wanted}, strict=False)
    trunk.freeze()
    return trunk


class EmbeddingNet(nn.Module):
    """x (B, 3, H, W) float in [0, 1] -> y_e (B, E)."""

    def __init__(self, cfg: EmbeddingConfig, trunk: nn.Module | None = None):
        super().__init__()
        self.cfg = cfg
        if cfg.base == "arm":
            # the pre-trained keypoint net is the frozen base (its conv layers and spatial softmax)
            from teachbot.perception.pretrain import ArmKeypointNet, arm_weights, load_keypoint_net

            if trunk is None:
                trunk = load_keypoint_net(arm_weights(cfg.base_weights))
            assert isinstance(trunk, ArmKeypointNet)
            for prm in trunk.parameters():
                prm.requires_grad_(False)
            self.base: nn.Module = trunk
            lin = cfg.embedding_dim - 9 if cfg.head == "pose_linear" else cfg.embedding_dim
            self.fc = nn.Linear(trunk.n_keypoints, lin)
            nn.init.zeros_(self.fc.bias)
            if cfg.head in ("pose", "pose_ft"):  # the pre-trained pose layer is the embedding
                self.fc.requires_grad_(False)
            if cfg.head == "pose_ft":  # ... and its MLP is fine-tuned (the conv layers stay frozen)
                for prm in trunk.pose.parameters():
                    prm.requires_grad_(True)
            return
        if cfg.base == "small":
            self.base = SmallBase(cfg.channels)
        else:
            self.base = trunk if trunk is not None else load_trunk(cfg.base_weights)  # type: ignore[arg-type]
        cin = int(self.base.out_channels)  # type: ignore[arg-type]
        self.head = nn.Sequential(  # "two additional convolutional layers" (the green blocks of Fig. 4)
            nn.Conv2d(cin, cfg.channels, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(cfg.channels, cfg.keypoints, 3, padding=1),
        )
        # Initialisation matters here: with T = 1 and PyTorch's default FC bias, an untrained net's
        # keypoints barely move (its feature maps are nearly flat) and the bias dominates the
        # normalised embedding, so every frame embeds alike and the hinge sits at alpha for ~260 of
        # 800 steps (and, for one seed, for all 800: a collapsed model). A sharp start (T = 0.02)
        # and a zero bias leave that plateau after ~40 steps on the arm demos.
        self.spatial_softmax = SpatialSoftmax(temperature=0.02)
        self.fc = nn.Linear(2 * cfg.keypoints, cfg.embedding_dim)
        nn.init.zeros_(self.fc.bias)

    def train(self, mode: bool = True) -> EmbeddingNet:
        super().train(mode)
        if self.cfg.base == "arm":
            self.base.train(False)  # frozen
        return self

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def tcn_forward(self, x: torch.Tensor) -> torch.Tensor:
        """What the time-contrastive loss sees: the embedding, except for ``pose_linear``, whose
        linear part alone is trained (exactly as ``head=linear``; the pose part is fixed)."""
        if self.cfg.head == "pose_linear":
            return self.fc(self.base.keypoints(x))  # type: ignore[operator,no-any-return]
        return self(x)  # type: ignore[no-any-return]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.cfg.base == "arm":
            kp = self.base.keypoints(x)  # type: ignore[operator]
            if self.cfg.head in ("pose", "pose_ft"):
                y = self._weighted_pose(kp)
            elif self.cfg.head == "pose_linear":
                w = float(self.cfg.linear_weight) ** 0.5
                y = torch.cat([self._weighted_pose(kp), w * self.fc(kp)], dim=-1)  # type: ignore[operator]
            else:
                y = self.fc(kp)
        else:
            y = self.fc(self.spatial_softmax(self.head(self.base(x))))
        return nn.functional.normalize(y, dim=-1) if self.cfg.normalize else y

    def _weighted_pose(self, kp: torch.Tensor) -> torch.Tensor:
        """The pose layer's 9 values (joint 3, joint 4, tool), the joints' scaled by sqrt(joint_weight)."""
        pose = self.base.pose(kp)  # type: ignore[operator]
        if self.cfg.joint_weight == 1.0:
            return pose  # type: ignore[no-any-return]
        scale = torch.ones(9, dtype=pose.dtype, device=pose.device)
        scale[:6] = float(self.cfg.joint_weight) ** 0.5
        return pose * scale  # type: ignore[no-any-return]


def build_model(cfg: EmbeddingConfig, seed: int = 0) -> EmbeddingNet:
    torch.manual_seed(seed)
    return EmbeddingNet(cfg)


def untrained_like(model: EmbeddingNet, seed: int = 0) -> EmbeddingNet:
    """The same architecture with *no* training at all (a random base too: for ``arm`` no
    pre-training, for ``resnet18`` random instead of the user's weights): the score's baseline."""
    torch.manual_seed(seed)
    cfg = model.cfg
    trunk: nn.Module | None = None
    if cfg.base == "resnet18":
        trunk = ResNet18Trunk()
        trunk.freeze()
    elif cfg.base == "arm":
        from teachbot.perception.pretrain import ArmKeypointNet

        trunk = ArmKeypointNet(model.base.channels, model.base.n_keypoints)  # type: ignore[arg-type]
    return EmbeddingNet(cfg, trunk=trunk).eval()


def save_model(path: str | Path, model: EmbeddingNet, meta: dict[str, Any] | None = None) -> Path:
    """Weights-only model file: config + state dict (+ JSON-able meta), written atomically."""
    from teachbot.io import atomic_save_torch

    return atomic_save_torch(
        path,
        {
            "format": FORMAT,
            "version": 1,
            "config": asdict(model.cfg),
            "state_dict": model.state_dict(),
            "meta": meta or {},
        },
    )


def load_model(path: str | Path) -> EmbeddingNet:
    """Rebuild a model saved by :func:`save_model` (the resnet trunk comes from the file itself)."""
    from teachbot.io import CheckpointError, load_torch

    ck = load_torch(path)
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a teachbot perception model")
    cfg = EmbeddingConfig(**ck["config"])
    trunk: nn.Module | None = None
    if cfg.base == "resnet18":
        trunk = ResNet18Trunk()
        trunk.freeze()
    elif cfg.base == "arm":  # the base's weights are in the model file itself
        from teachbot.perception.pretrain import ArmKeypointNet

        sd = ck["state_dict"]
        trunk = ArmKeypointNet(
            int(sd["base.features.3.weight"].shape[0]), int(sd["base.bottleneck.1.weight"].shape[0])
        )
    model = EmbeddingNet(cfg, trunk=trunk)
    model.load_state_dict(ck["state_dict"])
    model.eval()
    return model
