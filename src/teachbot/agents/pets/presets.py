"""The PETS planner presets: the one home of these numbers.

* ``realtime`` -- the 10 Hz preset, which *is* :class:`~teachbot.agents.pets.agent.PETSConfig`'s
  defaults (read from it, not copied): one particle per member, H = 10, CEM 100 / 10 x 3
  (<= 100 ms per action on one unloaded core; see benchmarks/README.md);
* ``paper`` -- PETS' reacher planner (Chua et al. 2018, App. A): 20 particles (TS-inf), H = 25,
  CEM 400 / 40 elites x 5 iterations;
* ``arm`` -- the ``realtime`` planner with the model tuned for the arm reacher: the
  joint-1 frame (``state_frame="arm_yaw"``, :mod:`teachbot.agents.pets.frames`) and a 3 x 128
  swish model (PETS: 4 x 200). On random sphere goals after 800 env steps (seed 100, 20 goals):
  success 0.95 with 4 x 200 and 0.95 with 3 x 128 (41 % of the CPU time) vs 0.70 for ``realtime``.

``configs/arm-reach-pets.toml`` (``arm``) and ``configs/arm-reach-pets-paper.toml`` (``paper``) spell the same values
out for the CLI; ``tests/pets/test_pets_presets.py`` checks that they agree with this module.
Torch threads are not part of a preset: a caller picks them (the experiments and configs use 1).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from teachbot.agents.pets.agent import PETSConfig

#: the planner fields a preset sets
PLANNER_KEYS: tuple[str, ...] = (
    "particles",
    "horizon",
    "population",
    "elites",
    "iterations",
    "max_train_steps",
)

REALTIME: dict[str, Any] = {k: getattr(PETSConfig(), k) for k in PLANNER_KEYS}
PAPER: dict[str, Any] = {
    "particles": 20,
    "horizon": 25,
    "population": 400,
    "elites": 40,
    "iterations": 5,
    "max_train_steps": 300,
}
ARM: dict[str, Any] = {**REALTIME, "state_frame": "arm_yaw", "hidden": 128, "layers": 3}
PRESETS: dict[str, dict[str, Any]] = {"realtime": REALTIME, "paper": PAPER, "arm": ARM}


def preset(name: str) -> dict[str, Any]:
    """A copy of the named preset's agent overrides; a clear error for an unknown name."""
    if name not in PRESETS:
        raise ValueError(f"PETS preset {name!r}: one of {', '.join(PRESETS)}")
    return dict(PRESETS[name])


def config(name: str, **overrides: Any) -> PETSConfig:
    """The PETSConfig of a preset (plus ``overrides``)."""
    return dataclasses.replace(PETSConfig(), **{**preset(name), **overrides})
