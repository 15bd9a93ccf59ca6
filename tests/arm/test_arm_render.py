"""Rendering the arm offscreen (MUJOCO_GL=osmesa). Runs in a fresh interpreter so the GL backend is
chosen before mujoco is imported; if rendering is unavailable this test fails, it does not skip."""

from __future__ import annotations

import json
import os
import subprocess
import sys

SCRIPT = r"""
import json, numpy as np
from teachbot import make_env
env = make_env("arm-reach", render_mode="rgb_array", render_size=(48, 64), domain_randomization=True)
env.reset(seed=0, options={"goal": [0.17, 0.0, 0.17]})
a = env.render()
robot = env.unwrapped.robot
b = robot.render(width=40, height=30, camera="top")
env.reset(seed=1, options={"goal": [0.17, 0.0, 0.17]})  # new colours / light
c = env.render()
env.reset(seed=0, options={"goal": [0.17, 0.0, 0.17]})
d = env.render()
print(json.dumps({"a": [list(a.shape), str(a.dtype), float(a.std())], "b": list(b.shape),
                  "dr_change": float(np.abs(a.astype(int) - c).mean()), "same_seed": bool((a == d).all())}))
"""


def test_render_shape_and_domain_randomization():
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, (
        f"offscreen rendering failed (is libosmesa6 installed?):\n{out.stderr[-2000:]}"
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["a"][:2] == [[48, 64, 3], "uint8"] and res["a"][2] > 5.0  # an image, not a blank frame
    assert res["b"] == [30, 40, 3]
    assert res["dr_change"] > 3.0  # other colours and light: the frame changes visibly
    assert res["same_seed"]  # and the same seed gives the same frame


CACHE_SCRIPT = r"""
import numpy as np
from teachbot.robots.arm.sim import SimArm
fresh = SimArm(); fresh.reset()
arm = SimArm(); arm.reset()
sizes = [(16 + 8 * i, 16 + 8 * i + 4) for i in range(SimArm.MAX_RENDERERS + 3)]
for w, h in sizes:
    assert arm.render(w, h).shape == (h, w, 3)
assert len(arm._renderers) == SimArm.MAX_RENDERERS, len(arm._renderers)
assert list(arm._renderers) == [(h, w) for w, h in sizes[-SimArm.MAX_RENDERERS:]], list(arm._renderers)
# closing the evicted renderers must not corrupt the others' GL objects (it did: garbled frames)
for w, h in sizes[-2:]:
    assert (arm.render(w, h) == fresh.render(w, h)).all(), (w, h)
arm.close()
try:
    arm.render(0, 16)
    raise SystemExit("a 0-wide render was accepted")
except ValueError as e:
    assert "0x16" in str(e), e
print("ok")
"""


def test_renderer_cache_is_bounded_and_keeps_the_recent_sizes():
    """Each render size holds a GL context: a caller cycling sizes must not grow them without bound
    (least recently used closed first, in its own context, so the frames of the others stay exact);
    a size < 1 is refused naming it. Fresh interpreter: see the top of this file."""
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    out = subprocess.run(
        [sys.executable, "-c", CACHE_SCRIPT], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
