"""The keypoint base pre-trained on teachbot's own renders (issue 12): file format, freezing, devices."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.perception.model import EmbeddingConfig, EmbeddingNet, load_model, save_model, untrained_like
from teachbot.perception.pretrain import WEIGHTS, PretrainConfig, load_keypoint_net, pretrain, resolve_device


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    out = tmp_path_factory.mktemp("kp") / "kp.safetensors"
    m = pretrain(
        PretrainConfig(poses=20, steps=3, batch_size=4, channels=8, keypoints=4), out, progress=False
    )
    return out, m


def test_pretrain_writes_safetensors_that_load_weights_only(tiny_weights):
    out, m = tiny_weights
    assert out.is_file() and np.isfinite(m["val_tool_error_m_median"]) and m["device"] == "cpu"
    net = load_keypoint_net(out)
    assert net.n_keypoints == 4 and net.channels == 8
    y = net(torch.rand(2, 3, 64, 64))
    assert y.shape == (2, 9) and net.keypoints(torch.rand(2, 3, 64, 64)).abs().max() <= 1.0


def test_arm_base_is_frozen_and_round_trips(tiny_weights, tmp_path):
    out, _ = tiny_weights
    cfg = EmbeddingConfig(base="arm", base_weights=str(out), head="linear", embedding_dim=5, normalize=False)
    net = EmbeddingNet(cfg)
    trainable = {n for n, p in net.named_parameters() if p.requires_grad}
    assert trainable == {"fc.weight", "fc.bias"}  # the keypoints stay as pre-trained
    net.train()
    assert not net.base.training
    save_model(tmp_path / "m.pt", net)
    back = load_model(tmp_path / "m.pt")  # the base comes from the model file, not the weights file
    x = torch.rand(3, 3, 64, 64)
    torch.testing.assert_close(back(x), net.eval()(x))
    fresh = untrained_like(back)
    assert not torch.allclose(fresh(x), back(x))  # a random base: the "untrained" baseline


def test_pose_head_needs_nine_dims_and_arm_base():
    with pytest.raises(ValueError, match="embedding_dim"):
        EmbeddingConfig(base="arm", head="pose", embedding_dim=8)
    with pytest.raises(ValueError, match="head"):
        EmbeddingConfig(base="small", head="linear")


def test_a_size_the_keypoint_net_cannot_take_is_refused_by_name():
    """size=32 used to fail inside the training loop with a matrix-shape error."""
    from teachbot.config import ConfigError

    with pytest.raises(ConfigError, match="size"):
        PretrainConfig(size=32)


def test_device_resolution():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="'gpu'"):
        resolve_device("gpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="cuda"):
            resolve_device("cuda")


def test_shipped_weights_are_small_and_load():
    assert WEIGHTS.is_file(), "the pre-trained keypoint base ships with the package"
    assert WEIGHTS.stat().st_size <= 10 * 2**20
    assert load_keypoint_net(WEIGHTS).n_keypoints > 0
