"""Issue 20 (1): browser-playable episode videos (H.264, yuv420p), filmstrips, TensorBoard clips.

One tiny arm-reach run (random agent, 60 steps, one evaluation) with ``eval_videos=1``, then
``teachbot eval --video 1`` on it: the files are decoded back and checked, the report links them,
and the TensorBoard event file holds the clip.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("av", reason="PyAV is the optional [video] extra (scripts/setup.sh installs it)")

from teachbot.video import probe_mp4, read_mp4, write_mp4  # noqa: E402


def test_write_mp4_is_h264_yuv420p_and_decodes_back(tmp_path):
    # a smooth gradient moving right by 2 px a frame; odd size 33x47 is padded to 34x48 (4:2:0)
    yy, xx = np.mgrid[0:33, 0:47]
    frames = np.stack(
        [np.stack([(xx * 5 + 2 * t) % 256, yy * 7, np.full_like(xx, 128)], -1) for t in range(12)]
    )
    p = write_mp4(tmp_path / "a.mp4", frames.astype(np.uint8), fps=10)
    info = probe_mp4(p)
    assert (info["codec"], info["pix_fmt"], info["frames"]) == ("h264", "yuv420p", 12)
    assert (info["width"], info["height"]) == (48, 34)
    back = read_mp4(p)[:, :33, :47].astype(float)
    # lossy (crf 23, chroma at half resolution): a smooth image comes back within a few levels
    assert np.abs(back - frames).mean() < 6.0
    # the moov atom before the media data (+faststart): a browser can start playing while loading
    head = p.read_bytes()[:4096]
    assert head.find(b"moov") != -1 and (head.find(b"mdat") == -1 or head.find(b"moov") < head.find(b"mdat"))


def _cli(*args, timeout=400):
    return subprocess.run(
        [sys.executable, "-m", "teachbot.cli", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.slow
def test_trainer_and_eval_videos_are_linked_and_logged(tmp_path):
    run = tmp_path / "run"
    r = _cli(
        "train", "--env", "arm-reach", "--agent", "random", "--steps", "60", "--out", str(run),
        "--set", "eval_every=0", "--set", "eval_episodes=1", "--set", "eval_videos=1",
        "--set", "progress=false", "--set", "env.max_episode_steps=20",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    vid = run / "videos" / "step60_ep0.mp4"
    info = probe_mp4(vid)
    # 20 steps + the reset frame, at the env's 240x320 render size
    assert (info["codec"], info["pix_fmt"], info["frames"], info["width"]) == ("h264", "yuv420p", 21, 320)
    assert (run / "videos" / "step60_ep0_filmstrip.png").stat().st_size > 5000
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"), size_guidance={"images": 0})
    acc.Reload()
    assert "eval/video" in acc.Tags()["images"]
    (img,) = acc.Images("eval/video")
    assert img.step == 60 and img.encoded_image_string[:6] == b"GIF89a" and img.width == 320

    r = _cli("eval", str(run), "--episodes", "2", "--video", "1", "--set", "max_episode_steps=20")
    assert r.returncode == 0, r.stderr[-3000:]
    saved = json.loads(next(run.glob("eval_arm-reach_*.json")).read_text())
    assert len(saved["videos"]) == 1 and probe_mp4(saved["videos"][0])["frames"] == 21
    assert "wrote:" in r.stderr and saved["videos"][0] in r.stderr  # eval says where its files are
    assert _cli("report", str(run)).returncode == 0
    report = (run / "report.md").read_text()
    assert "videos/step60_ep0.mp4" in report and "step60_ep0_filmstrip.png" in report
    assert f"videos/{saved['videos'][0].rsplit('/', 1)[1]}" in report and "## Saved evaluations" in report


@pytest.fixture
def test_envs():
    """Two envs registered for one test (and removed after it): one without a ``render_mode``
    argument, one whose renderer fails (as a gymnasium env without pygame does)."""
    import gymnasium

    from teachbot import registry
    from teachbot.envs.point import make_point_reach

    def no_render(max_episode_steps: int = 20):
        return make_point_reach(max_episode_steps=max_episode_steps)

    class Broken:
        def __init__(self, env):
            self.env, self.render_mode = env, "rgb_array"

        def __getattr__(self, name):
            return getattr(self.env, name)

        def render(self):
            raise RuntimeError("no display library")

    def broken_render(max_episode_steps: int = 20, render_mode=None):
        env = make_point_reach(max_episode_steps=max_episode_steps)
        return Broken(env) if render_mode else env

    names = {"test-no-render": no_render, "test-broken-render": broken_render}
    for n, f in names.items():
        registry.register("env", n)(f)
    yield names
    for n in names:
        registry._REGISTRY["env"].pop(n, None)
        gymnasium.envs.registry.pop(registry.gym_id_for(n), None)


@pytest.mark.parametrize(
    "env,why",
    [("test-no-render", "no render_mode argument"), ("test-broken-render", "RuntimeError: no display")],
)
def test_eval_video_on_an_env_that_cannot_render_fails_clearly(env, why, test_envs, tmp_path, capsys):
    from teachbot.cli import main

    run = tmp_path / "p"
    assert main(["train", "--env", env, "--agent", "random", "--steps", "30", "--out", str(run),
                 "--set", "progress=false"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "2", "--video", "1"]) == 2
    err = capsys.readouterr().err
    assert env in err and "cannot render" in err and why in err
    assert not list(run.glob("eval_*.json"))  # refused before evaluating: nothing half-written


def test_recorded_episode_video_is_browser_playable(tmp_path):
    # `teachbot record` / deploy datasets encode each episode's PNGs with datasets.write_video
    import cv2

    from teachbot.datasets import write_video

    pngs = []
    for t in range(5):
        img = np.full((31, 41, 3), 40 * t, np.uint8)  # BGR on disk, as OpenCV writes them
        img[..., 2] = 200  # red channel (BGR order): must come back as R in RGB
        pngs.append(tmp_path / f"{t:04d}.png")
        cv2.imwrite(str(pngs[-1]), img)
    p = write_video(pngs, tmp_path / "videos" / "episode_0000.mp4", fps=10)
    info = probe_mp4(p)
    assert (info["codec"], info["pix_fmt"], info["frames"]) == ("h264", "yuv420p", 5)
    back = read_mp4(p)
    assert abs(float(back[:, :31, :41, 0].mean()) - 200) < 8  # red stayed red
