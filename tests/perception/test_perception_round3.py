"""Issue 12 round 3: the codec augmentation of the pre-trainer, the fine-tuned pose layer with a
pose anchor (head=pose_ft) and the combined reward (head=pose_linear)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.config import ConfigError
from teachbot.perception.model import EmbeddingConfig, build_model, load_model, save_model
from teachbot.perception.pretrain import PretrainConfig, codec_roundtrip, pretrain, render_dataset
from teachbot.perception.tcn import TCNConfig, embed, train_tcn
from teachbot.perception.video import moving_square_video


@pytest.fixture(scope="module")
def tiny_base(tmp_path_factory):
    out = tmp_path_factory.mktemp("kp3") / "kp.safetensors"
    m = pretrain(
        PretrainConfig(poses=20, steps=3, batch_size=4, channels=8, keypoints=4, codec=0.5),
        out,
        progress=False,
    )
    return str(out), m


@pytest.fixture(scope="module")
def videos():
    return [moving_square_video(24, 64, seed=s) for s in range(2)]


def test_codec_roundtrip_keeps_shape_changes_pixels_a_little_and_is_repeatable():
    rng = np.random.default_rng(0)
    frames = np.repeat(np.repeat(rng.integers(0, 256, (30, 8, 8, 3), dtype=np.uint8), 8, 1), 8, 2)
    a, b = codec_roundtrip(frames, chunk=7), codec_roundtrip(frames, chunk=7)
    assert a.shape == frames.shape and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    mae = np.abs(a.astype(float) - frames).mean()
    assert 0.5 < mae < 40.0, mae  # lossy (the artefacts the base must learn to ignore) but the image


def test_pretrain_with_codec_reports_the_codec_validation_error(tiny_base):
    _, m = tiny_base
    assert np.isfinite(m["val_tool_error_m_median_codec"]) and np.isfinite(m["val_tool_error_m_median"])
    with pytest.raises(ConfigError, match="codec"):
        PretrainConfig(codec=1.5)
    m0 = PretrainConfig(poses=20)
    assert m0.codec == 0.0  # the shipped base's recipe is unchanged by default


def test_new_heads_refuse_bad_settings_by_name():
    with pytest.raises(ConfigError, match="embedding_dim"):
        EmbeddingConfig(base="arm", head="pose_ft", embedding_dim=8)
    with pytest.raises(ConfigError, match="embedding_dim"):
        EmbeddingConfig(base="arm", head="pose_linear", embedding_dim=9, normalize=False)
    with pytest.raises(ConfigError, match="normalize"):
        EmbeddingConfig(base="arm", head="pose_linear", embedding_dim=25, normalize=True)
    with pytest.raises(ConfigError, match="linear_weight"):
        EmbeddingConfig(base="arm", head="pose_linear", embedding_dim=25, normalize=False, linear_weight=-1)
    with pytest.raises(ConfigError, match="anchor_weight"):
        TCNConfig(anchor_weight=-1.0)


def _combo(base, lam):
    """The combined reward's config on ``base``: 9 pose values + a 4-wide linear layer, weight ``lam``."""
    return EmbeddingConfig(
        base="arm",
        base_weights=base,
        head="pose_linear",
        embedding_dim=13,
        normalize=False,
        linear_weight=lam,
    )


def test_pose_linear_reward_is_pose_distance_plus_lambda_linear_distance(tiny_base):
    base, _ = tiny_base
    lam = 0.3
    cfg = _combo(base, lam)
    net = build_model(cfg, seed=0).eval()
    x = torch.rand(5, 3, 64, 64)
    with torch.no_grad():
        y = net(x)
        pose, lin = net.base(x), net.fc(net.base.keypoints(x))
    assert y.shape == (5, 13)
    d = ((y[1:] - y[0]) ** 2).sum(-1)
    want = ((pose[1:] - pose[0]) ** 2).sum(-1) + lam * ((lin[1:] - lin[0]) ** 2).sum(-1)
    torch.testing.assert_close(d, want)
    torch.testing.assert_close(net.tcn_forward(x), lin)


def test_pose_linear_trains_the_same_linear_layer_as_head_linear(tiny_base, videos):
    """The combined reward's linear part is kp_linear's layer: same seed, same triplets, same weights."""
    base, _ = tiny_base
    cfg_lin = EmbeddingConfig(base="arm", base_weights=base, head="linear", embedding_dim=4, normalize=False)
    cfg_combo = _combo(base, 0.1)
    tcn = TCNConfig(steps=5, batch_size=4)
    a, b = build_model(cfg_lin, seed=0), build_model(cfg_combo, seed=0)
    train_tcn(a, videos, tcn)
    train_tcn(b, videos, tcn)
    torch.testing.assert_close(a.fc.weight, b.fc.weight)
    assert not torch.allclose(a.fc.weight, build_model(cfg_lin, seed=0).fc.weight)  # it did train


def test_pose_ft_trains_only_the_pose_layer_and_the_anchor_pulls_it_to_the_poses(tiny_base, videos, tmp_path):
    base, _ = tiny_base
    cfg = EmbeddingConfig(base="arm", base_weights=base, head="pose_ft", embedding_dim=9, normalize=False)
    net = build_model(cfg, seed=0)
    trainable = {n for n, p in net.named_parameters() if p.requires_grad}
    assert trainable == {f"base.pose.{i}.{k}" for i in (0, 2) for k in ("weight", "bias")}
    anchor = render_dataset(PretrainConfig(poses=16, seed=3), progress=False)

    def anchor_mse(m):
        with torch.no_grad():
            from teachbot.perception.triplets import to_tensor

            return float(
                torch.nn.functional.mse_loss(m.base(to_tensor(anchor[0])), torch.as_tensor(anchor[1]))
            )

    feats0 = net.base.features[0].weight.clone()
    before = anchor_mse(net)
    tcn = TCNConfig(steps=30, batch_size=4, lr=3e-3, alpha=0.0, anchor_weight=100.0, anchor_batch=8)
    h = train_tcn(net, videos, tcn, anchor=anchor)
    assert len(h["anchor_mse"]) == 30
    assert anchor_mse(net) < 0.7 * before  # the anchor term is optimised
    torch.testing.assert_close(net.base.features[0].weight, feats0)  # conv layers frozen
    save_model(tmp_path / "ft.pt", net)
    back = load_model(tmp_path / "ft.pt")  # the fine-tuned pose layer travels in the model file
    fr = videos[0][:3]
    np.testing.assert_allclose(embed(back, fr), embed(net, fr), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="anchor"):
        train_tcn(build_model(cfg, seed=0), videos, tcn, anchor=(anchor[0][:3], anchor[1][:2]))


def test_shipped_codec_base_is_selected_by_name_small_and_recorded_with_its_recipe():
    import json

    from safetensors import safe_open

    from teachbot.perception.pretrain import WEIGHTS, WEIGHTS_CODEC, arm_weights

    assert arm_weights(None) == WEIGHTS and arm_weights("default") == WEIGHTS
    assert arm_weights("codec") == WEIGHTS_CODEC and arm_weights("x/y.safetensors").name == "y.safetensors"
    assert WEIGHTS_CODEC.stat().st_size <= 10 * 2**20
    with safe_open(str(WEIGHTS_CODEC), framework="pt") as f:
        meta = f.metadata()
    assert json.loads(meta["config"])["codec"] == 0.5 and json.loads(meta["config"])["steps"] == 3000
    net = build_model(
        EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False, base_weights="codec")
    )
    shipped = build_model(EmbeddingConfig(base="arm", head="pose", embedding_dim=9, normalize=False))
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        assert not torch.allclose(net(x), shipped(x))  # another base, not the default one
