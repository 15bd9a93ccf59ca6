import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("RAY_DEDUP_LOGS", "0")
# CPU is the tested default: device="auto" would pick CUDA on a GPU machine (bench_gpu.py covers that)
os.environ.setdefault("TEACHBOT_DEVICE", "cpu")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
