"""Spatial softmax against hand-computed coordinates, the hinge loss, save/load, the ResNet trunk loader."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from teachbot.perception.model import (
    EmbeddingConfig,
    EmbeddingNet,
    ResNet18Trunk,
    SpatialSoftmax,
    build_model,
    load_model,
    load_trunk,
    save_model,
)
from teachbot.perception.tcn import embed, latent_reward, triplet_loss


def test_spatial_softmax_hand_computed_2x2():
    # logits [[0, ln 3], [0, 0]] -> p = [[1, 3], [1, 1]] / 6; x = (-1, 1) by column, y = (-1, 1) by row
    f = torch.tensor([[[[0.0, math.log(3.0)], [0.0, 0.0]]]])
    out = SpatialSoftmax()(f)
    assert out.shape == (1, 2)
    assert out[0, 0].item() == pytest.approx((-1 + 3 - 1 + 1) / 6)  # E[x] = 1/3
    assert out[0, 1].item() == pytest.approx((-(1 + 3) + (1 + 1)) / 6)  # E[y] = -1/3


@pytest.mark.parametrize("row,col", [(3, 10), (12, 2), (7, 7)])
def test_spatial_softmax_finds_a_synthetic_blob(row, col):
    h, w = 16, 20
    yy, xx = np.mgrid[0:h, 0:w]
    blob = 40.0 * np.exp(-((yy - row) ** 2 + (xx - col) ** 2) / 2.0)  # sharp peak at (row, col)
    flat = np.zeros((h, w))
    f = torch.tensor(np.stack([blob, flat])[None], dtype=torch.float32)  # channel 1: uniform
    out = SpatialSoftmax()(f)[0].detach().numpy()
    xs, ys = np.linspace(-1, 1, w), np.linspace(-1, 1, h)
    assert out[0] == pytest.approx(xs[col], abs=1e-3)
    assert out[1] == pytest.approx(ys[row], abs=1e-3)
    assert out[2:] == pytest.approx([0.0, 0.0], abs=1e-6)  # a flat map's expectation is the centre


def test_triplet_loss_is_the_hinge_max_not_min():
    ya = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    yp = torch.tensor([[1.0, 0.0], [0.1, 0.0]])
    yn = torch.tensor([[0.5, 0.0], [2.0, 0.0]])
    # triplet 1 violated: 0.2 + 1 - 0.25 = 0.95; triplet 2 satisfied: 0.2 + 0.01 - 4 < 0 -> 0
    assert triplet_loss(ya, yp, yn, alpha=0.2).item() == pytest.approx(0.95 / 2)


def test_latent_reward_values():
    y = np.array([[1.0, 2.0], [0.0, 0.0]])
    assert latent_reward(y, np.array([1.0, 0.0])) == pytest.approx([-4.0, -1.0])


def test_embedding_shape_norm_and_save_load_roundtrip(tmp_path):
    cfg = EmbeddingConfig(image_size=32, embedding_dim=8)
    m = build_model(cfg, seed=3)
    frames = np.random.default_rng(0).integers(0, 256, (5, 32, 32, 3), dtype=np.uint8)
    y = embed(m, frames)
    assert y.shape == (5, 8)
    assert np.linalg.norm(y, axis=1) == pytest.approx(np.ones(5), abs=1e-5)
    save_model(tmp_path / "m.pt", m)
    torch.load(tmp_path / "m.pt", weights_only=True)  # loadable without running code
    assert np.array_equal(embed(load_model(tmp_path / "m.pt"), frames), y)
    assert not np.array_equal(embed(build_model(cfg, seed=4), frames), y)  # seed matters


@pytest.mark.parametrize("suffix", [".safetensors", ".pt"])
def test_resnet_trunk_loads_user_weights_frozen(tmp_path, suffix):
    torch.manual_seed(0)
    src = ResNet18Trunk()
    sd = {k: v for k, v in src.state_dict().items() if k not in ("mean", "std")}
    sd["fc.weight"] = torch.zeros(10, 512)  # keys past the cut (a full ResNet file) are ignored
    path = tmp_path / f"r18{suffix}"
    if suffix == ".safetensors":
        from safetensors.torch import save_file

        save_file({k: v.contiguous() for k, v in sd.items()}, str(path))
    else:
        torch.save(sd, path)
    trunk = load_trunk(path)
    assert all(not p.requires_grad for p in trunk.parameters())
    assert torch.equal(trunk.conv1.weight, src.conv1.weight)
    cfg = EmbeddingConfig(base="resnet18", base_weights=str(path), image_size=32)
    model = EmbeddingNet(cfg)
    before = model.base.layer2[0].conv1.weight.clone()
    opt = torch.optim.SGD(model.trainable_parameters(), lr=1.0)
    model.train()
    assert not model.base.training  # frozen BatchNorm stays in eval mode
    model(torch.rand(4, 3, 32, 32)).sum().backward()
    opt.step()
    assert torch.equal(model.base.layer2[0].conv1.weight, before)  # the trunk did not move
    assert model.base.layer2[0].conv1.weight.grad is None
    save_model(tmp_path / "full.pt", model)
    x = torch.rand(2, 3, 32, 32)
    assert torch.allclose(load_model(tmp_path / "full.pt")(x), model.eval()(x))


def test_resnet_trunk_missing_keys_and_missing_file(tmp_path):
    torch.save({"conv1.weight": torch.zeros(64, 3, 7, 7)}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="lacks"):
        load_trunk(tmp_path / "bad.pt")
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_trunk(tmp_path / "nope.pt")
