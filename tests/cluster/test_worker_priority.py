"""Ray renices its workers by +15 by default: on a busy machine an experiment's seeds then starve.
The runner's Ray keeps them at the driver's priority (a ``nice -n 5`` driver still lowers them)."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # starts a local Ray instance in a fresh process (tens of seconds)

SCRIPT = r"""
import os
os.nice(3)  # as if started with `nice -n 3`
from teachbot.experiments.runner import init_ray
import ray
init_ray(None, 1)
print(os.nice(0), ray.get(ray.remote(lambda: os.nice(0)).remote()))
"""


def test_ray_workers_run_at_the_drivers_priority():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    driver, worker = map(int, r.stdout.split()[-2:])
    assert driver >= 3 and worker == driver, r.stdout
