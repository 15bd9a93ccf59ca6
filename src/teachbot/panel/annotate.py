"""Labelling the rover's situations from the page: the annotation file of ``teachbot annotate``.

The file is :class:`teachbot.agents.hitl.annotate.Annotations` (JSON, saved atomically after every
label), so the page, ``teachbot annotate label FILE`` and ``teachbot train --agent hitl --set
agent.annotations=FILE`` all read and write the same thing, and a labelling session left half
way is resumed by either. A new file comes from the same random walk as ``teachbot annotate
walk`` (Human-in-the-loop Transfer Learning §2.1) in the simulated arena.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

_LOCK = threading.Lock()  # one label at a time: load, change, save


def walk(path: Path, steps: int, seed: int) -> dict[str, Any]:
    """A random walk in the simulated arena, saved as a new annotation file (never overwrites)."""
    from teachbot.agents.hitl.annotate import Annotations, random_walk
    from teachbot.envs.arena import make_arena

    if path.exists():
        raise ValueError(f"{path.name} exists (it may hold labels): choose a new name")
    if not 1 <= steps <= 2000:
        raise ValueError(f"steps {steps}: between 1 and 2000")
    env = make_arena()
    try:
        w = random_walk(env, steps, seed)
    finally:
        env.close()
    ann = Annotations.new(w["readings"], source="sim", seed=seed, steps=steps, actions=w["actions"].tolist())
    path.parent.mkdir(parents=True, exist_ok=True)
    ann.save(path)
    return {"file": path.name, "readings": len(ann.readings)}


def show(path: Path) -> dict[str, Any]:
    """Every situation (the four ranges), its label and Algorithm 2's suggestion."""
    from teachbot.agents.hitl.annotate import Annotations, rule_label
    from teachbot.envs.arena import ACTIONS, SENSORS

    ann = Annotations.load(path)
    return {
        "file": path.name,
        "sensors": list(SENSORS),
        "actions": list(ACTIONS),
        "annotator": ann.annotator,
        "readings": ann.readings.round(1).tolist(),
        "labels": [None if v < 0 else ACTIONS[v] for v in ann.labels.tolist()],
        "suggest": [ACTIONS[rule_label(r)] for r in ann.readings],
        "done": ann.done,
        "next": ann.next_unlabelled(),
    }


def label(path: Path, index: int, action: str | None, annotator: str = "") -> dict[str, Any]:
    """Label situation ``index`` (None clears it); saved at once."""
    from teachbot.agents.hitl.annotate import Annotations, action_index

    with _LOCK:
        ann = Annotations.load(path)
        if not isinstance(index, int) or not 0 <= index < len(ann.labels):
            raise ValueError(f"situation {index!r}: the file has {len(ann.labels)} (0-{len(ann.labels) - 1})")
        ann.labels[index] = -1 if action is None else action_index(action)
        if annotator:
            ann.annotator = annotator[:80]
        elif not ann.annotator:
            ann.annotator = "human (panel)"
        ann.save(path)
    return show(path)


def label_rule(path: Path, expr: str | None, only_unlabelled: bool = True) -> dict[str, Any]:
    """Label with Algorithm 2 (``expr`` None) or an expression over front/rear/right/left."""
    from teachbot.agents.hitl.annotate import Annotations, expression_rule, label_all, rule_label

    rule = expression_rule(expr) if expr else rule_label
    with _LOCK:
        ann = Annotations.load(path)
        new = label_all(ann.readings, rule)
        ann.labels = np.where(ann.labels >= 0, ann.labels, new) if only_unlabelled else new
        ann.annotator = ann.annotator or (f"expr: {expr}" if expr else "Algorithm 2")
        ann.save(path)
    return show(path)
