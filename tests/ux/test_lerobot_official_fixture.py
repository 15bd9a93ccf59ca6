"""Issue 20 (2): a LeRobotDataset written by the official ``lerobot`` (0.7.1, its own
``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` / ``finalize``; AV1 video) is read by
teachbot. The fixture was made by ``scripts/lerobot_interop.sh --fixture`` in a side venv; CI has
no ``lerobot``, so this test reads the committed files. Every value is a formula of (episode,
frame): ``official_values`` in scripts/lerobot_interop.py, which wrote them.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "pyarrow", reason="pyarrow is the optional [lerobot] extra (scripts/setup.sh installs it)"
)
pytest.importorskip("av", reason="PyAV is the optional [video]/[lerobot] extra")

from teachbot.lerobot_format import LeRobotFormatError, read_lerobot_dataset, transitions  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "fixtures" / "lerobot_official"


def _script():
    spec = importlib.util.spec_from_file_location("lerobot_interop", ROOT / "scripts" / "lerobot_interop.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_teachbot_reads_the_official_writers_dataset():
    s = _script()
    info = json.loads((FIXTURE / "meta" / "info.json").read_text())
    assert info["features"][s.KEY]["info"]["video.codec"] == "av1"  # lerobot's default, not teachbot's H.264
    eps = read_lerobot_dataset(FIXTURE)
    assert [len(e["state"]) for e in eps] == list(s.OFFICIAL_LENGTHS)
    for e_i, ep in enumerate(eps):
        want = [s.official_values(e_i, t) for t in range(s.OFFICIAL_LENGTHS[e_i])]
        assert ep["episode_index"] == e_i and ep["tasks"] == [s.OFFICIAL_TASKS[e_i]]
        np.testing.assert_array_equal(ep["state"], np.stack([w["observation.state"] for w in want]))
        np.testing.assert_array_equal(ep["action"], np.stack([w["action"] for w in want]))
        np.testing.assert_allclose(ep["reward"], [w["next.reward"][0] for w in want])
        assert ep["done"].tolist() == [bool(w["next.done"][0]) for w in want]
        np.testing.assert_allclose(ep["timestamp"], np.arange(len(want)) / s.OFFICIAL_FPS, atol=1e-6)
        frames = ep[s.KEY].astype(float)
        assert frames.shape == (len(want), *s.OFFICIAL_HW, 3)
        mae = np.abs(frames - np.stack([w[s.KEY] for w in want])).mean(axis=(1, 2, 3))
        assert mae.max() <= s.MAX_FRAME_MAE, mae
        # the check can fail: the neighbouring frame (red 20 levels apart) is further than the bound
        if len(want) > 1:
            shifted = np.abs(frames[:-1] - np.stack([w[s.KEY] for w in want[1:]])).mean(axis=(1, 2, 3))
            assert shifted.min() > s.MAX_FRAME_MAE, shifted
    tr = transitions(eps)
    n = sum(s.OFFICIAL_LENGTHS) - len(s.OFFICIAL_LENGTHS)
    assert tr["obs"].shape == (n, 4) and tr["action"].shape == (n, 2) and tr["reward"].shape == (n,)
    np.testing.assert_array_equal(tr["next_obs"][0], eps[0]["state"][1])
    assert not tr["terminated"].any()  # the done step has no next state, so no transition


def test_a_version_teachbot_does_not_read_is_named(tmp_path):
    root = tmp_path / "v21"
    shutil.copytree(FIXTURE, root)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["codebase_version"] = "v2.1"
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(LeRobotFormatError, match=r"info\.json: codebase_version 'v2\.1', expected v3\.0"):
        read_lerobot_dataset(root)
