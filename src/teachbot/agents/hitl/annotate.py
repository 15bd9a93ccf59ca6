"""Data acquisition and human annotation (Human-in-the-loop Transfer Learning §2.1, Algorithms 1-2).

* :func:`random_walk`: the robot starts at the centre and performs 100 random actions; the four
  readings before each action are recorded (no learning).
* :func:`rule_label`: the human-guided fixed evaluation of Algorithm 2 (move away from the sensor
  with the smallest reading).
* :func:`expression_rule`: any user rule as a Python expression over ``front, rear, right, left``
  (also ``back``), e.g. ``"'backward' if front < 25 else 'forward'"``; evaluated on a whitelisted
  AST (no attribute access, no imports, only min/max/abs calls).
* :class:`Annotations`: the dataset file (JSON, human readable) that ``teachbot annotate`` writes
  after every label, so an interrupted labelling run resumes where it stopped.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from teachbot.envs.arena import ACTIONS, SENSORS
from teachbot.io import atomic_write_json
from teachbot.rollout import Callback, FunctionPolicy, Step, rollout

#: the longest range an annotation may hold: the rover driver's bound (10 m; its sensors reach ~4 m)
MAX_RANGE_CM = 1000.0

FORMAT = "teachbot-hitl-annotations/1"
#: Algorithm 2: nearest sensor -> action away from it
AWAY = {"front": "backward", "rear": "forward", "right": "left", "left": "right"}
ALIASES = {
    "f": "forward",
    "forward": "forward",
    "b": "backward",
    "back": "backward",
    "backward": "backward",
    "r": "right",
    "right": "right",
    "l": "left",
    "left": "left",
}


def action_index(value: Any) -> int:
    """An action name, alias (f/b/r/l, back) or index 0..3 -> index; ValueError otherwise."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 0 <= int(value) < 4:
        return int(value)
    if isinstance(value, str):
        v = value.strip().lower()
        if v in ALIASES:
            return ACTIONS.index(ALIASES[v])
        if v.isdigit() and 0 <= int(v) < 4:
            return int(v)
    raise ValueError(f"{value!r} is not an action: use {', '.join(ACTIONS)} (f/b/r/l) or 0-3")


def rule_label(reading: np.ndarray) -> int:
    """Algorithm 2 for one reading (front, rear, right, left) [cm]; ties go to the first sensor."""
    nearest = SENSORS[int(np.argmin(np.asarray(reading, float)))]
    return ACTIONS.index(AWAY[nearest])


_ALLOWED = (
    ast.Expression,
    ast.IfExp,
    ast.BoolOp,
    ast.And,
    ast.Or,
    ast.UnaryOp,
    ast.Not,
    ast.USub,
    ast.UAdd,
    ast.Compare,
    ast.Lt,
    ast.LtE,
    ast.Gt,
    ast.GtE,
    ast.Eq,
    ast.NotEq,
    ast.BinOp,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Name,
    ast.Load,
    ast.Constant,
    ast.Call,
)
_FUNCS: dict[str, Callable[..., Any]] = {"min": min, "max": max, "abs": abs}


MAX_EXPR = 2000  # characters: a labelling rule is a line, not a program


def expression_rule(expr: str) -> Callable[[np.ndarray], int]:
    """A labelling rule from an expression; raises ValueError naming what is not allowed (the
    expression is quoted shortened: a huge one never makes a huge message)."""
    shown = expr if len(expr) <= 80 else f"{expr[:60]}... ({len(expr)} characters)"
    if len(expr) > MAX_EXPR:
        raise ValueError(f"rule {shown!r}: longer than {MAX_EXPR} characters")
    expr_full, expr = expr, shown  # messages below quote the short form
    try:
        tree = ast.parse(expr_full, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as e:
        raise ValueError(f"rule {expr!r}: not a Python expression ({getattr(e, 'msg', e)})") from None
    names = {*SENSORS, "back", *_FUNCS}
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED):
            raise ValueError(f"rule {expr!r}: {type(node).__name__} is not allowed")
        if isinstance(node, ast.Name) and node.id not in names:
            raise ValueError(f"rule {expr!r}: unknown name {node.id!r} (use {', '.join(sorted(names))})")
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in _FUNCS):
            raise ValueError(f"rule {expr!r}: only min/max/abs may be called")
    code = compile(tree, "<rule>", "eval")

    def rule(reading: np.ndarray) -> int:
        env = {**dict(zip(SENSORS, map(float, reading))), "back": float(reading[1]), **_FUNCS}
        try:
            value = eval(code, {"__builtins__": {}}, env)  # noqa: S307 - whitelisted AST above
        except (ArithmeticError, TypeError, ValueError, RecursionError) as e:
            raise ValueError(
                f"rule {expr!r} failed on reading {np.round(reading, 2).tolist()}: {e}"
            ) from None
        return action_index(value)

    return rule


def label_all(readings: np.ndarray, rule: Callable[[np.ndarray], Any]) -> np.ndarray:
    """Apply ``rule`` (returns an action name or index) to each row of ``readings`` (N, 4)."""
    return np.array([action_index(rule(np.asarray(r, float))) for r in readings], dtype=np.int64)


class _Walk(Callback):
    """Records the readings before each action, the actions and the poses (NaN where unknown)."""

    def __init__(self, env: Any):
        self.env = env
        self.readings: list[np.ndarray] = []
        self.actions: list[int] = []
        self.poses: list[np.ndarray] = []
        self.pose = np.full(3, np.nan)

    def on_episode_start(self, episode: int, obs: Any, info: dict[str, Any]) -> None:
        state = getattr(self.env.unwrapped, "robot_state", None)
        if state is not None and "pose" in state.sensors:
            self.pose = np.asarray(state.sensors["pose"], float)

    def on_step(self, step: Step) -> None:
        self.readings.append(np.asarray(step.obs[:4], float))
        self.actions.append(int(step.action))
        self.poses.append(self.pose)
        self.pose = np.asarray(step.info.get("pose", np.full(3, np.nan)), float)


def random_walk(env: Any, steps: int = 100, seed: int = 0) -> dict[str, np.ndarray]:
    """§2.1 data acquisition: ``steps`` uniformly random actions from the centre of the arena.

    Returns readings (steps, 4) [cm] taken before each action, the actions, and poses (steps, 3)
    where the robot reports them (NaN otherwise). The walk is one run of ``steps`` actions, which
    may be longer than the env's episodes: its time limit is lifted for the walk.
    """
    rng = np.random.default_rng(seed)
    if not isinstance(env.action_space, spaces.Discrete):
        raise ValueError("random_walk needs the four discrete actions (make the arena with continuous=False)")
    n = int(env.action_space.n)
    base = env.unwrapped
    limit = getattr(base, "max_episode_steps", None)
    walk = _Walk(env)
    ep_seed = int(rng.integers(2**31 - 1))
    try:
        if limit is not None and limit < steps:
            base.max_episode_steps = steps
        policy = FunctionPolicy(lambda obs: int(rng.integers(n)))
        rollout(env, policy, seeds=[ep_seed], n_steps=steps, options={"start": "centre"}, callbacks=[walk])
    finally:
        if limit is not None:
            base.max_episode_steps = limit
    return {
        "readings": np.asarray(walk.readings),
        "actions": np.asarray(walk.actions),
        "poses": np.asarray(walk.poses),
    }


@dataclass
class Annotations:
    """Readings and their labels (-1: not yet labelled), saved as JSON."""

    readings: np.ndarray
    labels: np.ndarray
    annotator: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def new(cls, readings: np.ndarray, **meta: Any) -> Annotations:
        r = np.asarray(readings, float)
        if r.ndim != 2 or r.shape[1] != 4 or not np.isfinite(r).all() or (r < 0).any():
            raise ValueError(f"readings must be finite, >= 0 and (N, 4) [cm], got shape {r.shape}")
        return cls(r, np.full(len(r), -1, np.int64), "", dict(meta))

    @property
    def done(self) -> int:
        return int((self.labels >= 0).sum())

    def next_unlabelled(self) -> int | None:
        todo = np.flatnonzero(self.labels < 0)
        return int(todo[0]) if len(todo) else None

    def save(self, path: str | Path) -> Path:
        return atomic_write_json(
            path,
            {
                "format": FORMAT,
                "sensors": list(SENSORS),
                "actions": list(ACTIONS),
                "annotator": self.annotator,
                "readings_cm": self.readings.round(3).tolist(),
                "labels": [None if v < 0 else ACTIONS[v] for v in self.labels.tolist()],
                "meta": self.meta,
            },
        )

    @classmethod
    def load(cls, path: str | Path) -> Annotations:
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"annotation file {str(p)!r} cannot be read: {e}") from None
        if not isinstance(d, dict):
            raise ValueError(f"{str(p)!r} is not a {FORMAT} file (a JSON {type(d).__name__}, not an object)")
        if d.get("format") != FORMAT:
            raise ValueError(f"{str(p)!r} is not a {FORMAT} file (format={str(d.get('format'))[:40]!r})")
        for key in ("labels", "readings_cm"):
            if not isinstance(d.get(key), list):
                raise ValueError(f"{str(p)!r}: no {key!r} list (a damaged or foreign annotation file)")
        try:
            labels = np.array([-1 if v is None else action_index(v) for v in d["labels"]], np.int64)
        except ValueError as e:
            raise ValueError(f"{str(p)!r}: a label {str(e)[:120]}") from None
        try:
            readings = np.asarray(d["readings_cm"], float)
        except (TypeError, ValueError):
            raise ValueError(f"{str(p)!r}: readings_cm is not a list of numbers") from None
        if readings.ndim != 2 or readings.shape[1:] != (4,):
            raise ValueError(f"{str(p)!r}: readings_cm has shape {readings.shape}, expected (N, 4)")
        bad = np.flatnonzero(
            ~np.isfinite(readings).all(axis=1)
            | (readings < 0).any(axis=1)
            | (readings > MAX_RANGE_CM).any(axis=1)
        )
        if len(bad):
            raise ValueError(
                f"{str(p)!r}: reading {int(bad[0])} is {readings[bad[0]].tolist()}: ranges must be finite and "
                f"in 0..{MAX_RANGE_CM:g} cm ({len(bad)} bad readings)"
            )
        if len(labels) != len(readings):
            raise ValueError(f"{str(p)!r}: {len(readings)} readings but {len(labels)} labels")
        if not isinstance(d.get("meta", {}), dict) or not isinstance(d.get("annotator", ""), str):
            raise ValueError(f"{str(p)!r}: meta must be an object and annotator a string")
        return cls(readings, labels, d.get("annotator", ""), d.get("meta", {}))
