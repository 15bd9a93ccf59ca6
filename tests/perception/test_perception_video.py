"""Video folders: round trip through OpenCV, and clear errors that name the missing/unreadable file."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.cli import main
from teachbot.perception.video import (
    VideoError,
    list_videos,
    moving_square_video,
    read_folder,
    read_image,
    read_video,
    write_image,
    write_video,
)


@pytest.mark.parametrize("suffix", [".avi", ".mp4"])
def test_write_read_roundtrip(tmp_path, suffix):
    v = moving_square_video(12, 32, 6, seed=0, noise=0)
    write_video(tmp_path / f"a{suffix}", v)
    r = read_video(tmp_path / f"a{suffix}", size=32)
    assert r.shape == v.shape and r.dtype == np.uint8
    assert np.abs(r.astype(int) - v.astype(int)).mean() < 12  # lossy codecs, but the same picture

    # the square is found at the same place (centroid of the bright pixels, within a pixel)
    def centre(img):
        g = img.astype(float).sum(-1)
        ys, xs = np.nonzero(g > (g.min() + g.max()) / 2)
        return ys.mean(), xs.mean()

    assert centre(r[-1]) == pytest.approx(centre(v[-1]), abs=1.0)
    assert read_video(tmp_path / f"a{suffix}", size=16).shape == (12, 16, 16, 3)


def test_missing_video_names_the_file(tmp_path):
    with pytest.raises(VideoError, match="ghost.mp4.*does not exist"):
        read_video(tmp_path / "ghost.mp4")


def test_unreadable_video_in_a_folder_names_the_file(tmp_path):
    write_video(tmp_path / "good.avi", moving_square_video(8, 32, seed=1))
    (tmp_path / "broken.mp4").write_bytes(b"this is not a video at all" * 10)
    (tmp_path / "notes.txt").write_text("ignored: not a video suffix")
    assert [p.name for p in list_videos(tmp_path)] == ["broken.mp4", "good.avi"]
    with pytest.raises(VideoError, match="broken.mp4"):
        read_folder(tmp_path)


def test_empty_or_missing_folder(tmp_path):
    with pytest.raises(VideoError, match="holds no video file"):
        read_folder(tmp_path)
    with pytest.raises(VideoError, match="nowhere.*does not exist"):
        read_folder(tmp_path / "nowhere")


def test_too_short_video_is_refused_by_name(tmp_path):
    write_video(tmp_path / "short.avi", moving_square_video(2, 32, seed=1))
    with pytest.raises(VideoError, match="short.avi.*2 frame"):
        read_folder(tmp_path, min_frames=3)


def test_goal_image_from_png_or_last_video_frame(tmp_path):
    v = moving_square_video(10, 32, seed=2, noise=0)
    write_image(tmp_path / "g.png", v[-1])
    assert np.array_equal(read_image(tmp_path / "g.png", 32), v[-1])  # png is lossless
    write_video(tmp_path / "d.avi", v)
    assert np.abs(read_image(tmp_path / "d.avi", 32).astype(int) - v[-1]).mean() < 12
    (tmp_path / "x.png").write_bytes(b"garbage")
    with pytest.raises(VideoError, match="x.png"):
        read_image(tmp_path / "x.png")


def test_cli_reports_the_bad_file_with_exit_code_2(tmp_path, capsys):
    (tmp_path / "bad.avi").write_bytes(b"\x00" * 100)
    assert main(["perception", "train", "--videos", str(tmp_path), "--out", str(tmp_path / "m.pt")]) == 2
    assert "bad.avi" in capsys.readouterr().err
