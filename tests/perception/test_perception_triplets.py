"""The triplet sampler respects its margins; the margin schedule; augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teachbot.perception.triplets import MarginSchedule, TripletSampler, augment, margins_in_frames


@pytest.mark.parametrize("pos,neg", [(0.05, 0.4), (0.1, 0.2), (0.03, 0.1)])
def test_sampler_respects_margins(pos, neg):
    lengths = [100, 37, 12, 3]
    s = TripletSampler(lengths, np.random.default_rng(0))
    idx = s.sample(4000, pos, neg)
    L = np.asarray(lengths)[idx.video]
    pm = np.array([margins_in_frames(n, pos, neg)[0] for n in L])
    nm = np.array([margins_in_frames(n, pos, neg)[1] for n in L])
    for a in (idx.anchor, idx.positive, idx.negative):
        assert np.all((a >= 0) & (a < L))
    dp, dn = np.abs(idx.positive - idx.anchor), np.abs(idx.negative - idx.anchor)
    assert np.all((dp >= 1) & (dp <= pm))
    assert np.all(dn >= nm)
    assert np.all(nm > pm)
    # every video is used, in proportion to its length (100/152 ~ 0.66)
    assert np.mean(idx.video == 0) == pytest.approx(100 / 152, abs=0.03)
    # both sides of the anchor are used for positives
    assert np.any(idx.positive > idx.anchor) and np.any(idx.positive < idx.anchor)


def test_margins_in_frames_hand_values():
    assert margins_in_frames(100, 0.05, 0.4) == (5, 40)
    assert margins_in_frames(10, 0.01, 0.05) == (1, 2)  # pos >= 1 frame, neg > pos
    assert margins_in_frames(3, 0.5, 0.9) == (1, 2)  # capped so a negative exists: pos < neg <= T - 1
    with pytest.raises(ValueError):
        margins_in_frames(2, 0.1, 0.5)


def test_margin_schedule_is_updated_every_while():
    s = MarginSchedule(pos_start=0.1, pos_final=0.05, neg_start=0.4, neg_final=0.1, every=100, decay=0.5)
    assert s.at(0) == (0.1, 0.4) and s.at(99) == (0.1, 0.4)  # constant inside a period
    assert s.at(100) == pytest.approx((0.05, 0.2))
    assert s.at(250) == pytest.approx((0.05, 0.1))
    assert s.at(10_000) == pytest.approx((0.05, 0.1))  # floors


def test_sampler_is_seeded_and_rejects_short_videos():
    a = TripletSampler([50, 20], np.random.default_rng(5)).sample(64, 0.05, 0.3)
    b = TripletSampler([50, 20], np.random.default_rng(5)).sample(64, 0.05, 0.3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="3 frames"):
        TripletSampler([50, 2], np.random.default_rng(0))


def test_augment_identity_determinism_and_rotation():
    x = torch.rand(4, 3, 16, 16, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(augment(x, torch.Generator().manual_seed(1), jitter=0, max_degrees=0), x)
    a = augment(x, torch.Generator().manual_seed(1))
    b = augment(x, torch.Generator().manual_seed(1))
    assert torch.equal(a, b) and a.shape == x.shape and a.min() >= 0 and a.max() <= 1
    assert not torch.allclose(a, x)
    # a 90 degree rotation of a one-pixel-wide vertical bar is a horizontal bar
    img = torch.zeros(1, 3, 9, 9)
    img[..., :, 4] = 1.0
    import teachbot.perception.triplets as T

    g = torch.Generator().manual_seed(0)
    orig = torch.rand
    try:
        T.torch.rand = lambda *s, **k: torch.ones(*s)  # type: ignore[assignment]  # angle = +max
        r = augment(img, g, jitter=0, max_degrees=90)
    finally:
        T.torch.rand = orig  # type: ignore[assignment]
    assert r[0, 0, 4, :].mean() > 0.9 and r[0, 0, 0, 4] < 0.1


def test_per_triplet_margins_and_multiscale_draws():
    from teachbot.perception.triplets import multiscale_margins

    rng = np.random.default_rng(1)
    pos, neg = multiscale_margins(2000, 0.03, rng)
    assert np.all((pos >= 0.03) & (pos <= 0.3)) and np.allclose(neg, np.minimum(2 * pos, 0.95))
    idx = TripletSampler([100], rng).sample(2000, pos, neg)
    pm = np.array([margins_in_frames(100, p, n)[0] for p, n in zip(pos, neg)])
    nm = np.array([margins_in_frames(100, p, n)[1] for p, n in zip(pos, neg)])
    dp, dn = np.abs(idx.positive - idx.anchor), np.abs(idx.negative - idx.anchor)
    assert np.all((dp >= 1) & (dp <= pm)) and np.all(dn >= nm)
    assert dp.max() > 20  # wide positives do occur (pos margin up to 30 frames)
