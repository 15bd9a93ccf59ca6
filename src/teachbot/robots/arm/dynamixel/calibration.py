"""Calibration of an OpenMANIPULATOR-X: servo IDs, zero offsets, directions, limits, in one JSON file.

The one place where joint angles (radians, :mod:`teachbot.robots.arm.model`'s convention) become
servo units and back::

    ticks = zero_ticks + direction * q * 4096 / (2 pi)          (position)
    q     = direction * (ticks - zero_ticks) * 2 pi / 4096
    qdot  = direction * units * 0.229 rpm * 2 pi / 60            (velocity)
    amps  = |units| * 2.69 mA                                    (current, sign dropped)

File (``openmanipulator_x.json`` next to this module is the default)::

    {"format": 1, "ids": [11, 12, 13, 14], "zero_ticks": [2048, 2048, 2048, 2048],
     "direction": [1, 1, 1, 1], "low": [...], "high": [...],          # radians, optional
     "current_limit_a": 1.5, "trip_current_a": 2.0, "velocity_limit_rad_s": 4.0}

:func:`load_calibration` checks it at start-up: IDs distinct in 0..252, directions +-1, the limits
inside the model's :data:`~teachbot.robots.arm.model.JOINT_LOW` / ``JOINT_HIGH`` and their tick images
inside the goal range of the servos' operating mode (current-based position, mode 5: +-1,048,575;
joint 1's +-pi is ticks 0..4096 with the default zero, which single-turn mode 3's 0..4095 could not
hold); any failure is one :class:`CalibrationError` naming the file, field and value.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachbot.robots.arm.dynamixel.protocol import AMP_PER_UNIT, MULTI_TURN_MAX, RPM_PER_UNIT, TICKS_PER_REV
from teachbot.robots.arm.model import JOINT_HIGH, JOINT_LOW

DEFAULT_FILE = Path(__file__).with_name("openmanipulator_x.json")
FORMAT = 1
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
RAD_S_PER_UNIT = RPM_PER_UNIT * 2.0 * math.pi / 60.0


class CalibrationError(ValueError):
    """A calibration file that is missing, malformed or inconsistent with the arm's limits."""


@dataclass(frozen=True)
class Calibration:
    ids: tuple[int, ...] = (11, 12, 13, 14)
    zero_ticks: tuple[float, ...] = (2048.0, 2048.0, 2048.0, 2048.0)
    direction: tuple[int, ...] = (1, 1, 1, 1)
    low: tuple[float, ...] = field(default_factory=lambda: tuple(JOINT_LOW.tolist()))
    high: tuple[float, ...] = field(default_factory=lambda: tuple(JOINT_HIGH.tolist()))
    current_limit_a: float = 1.5  # the servo's own current limit (current-based position mode)
    trip_current_a: float = 2.0  # the server's over-current lockdown
    velocity_limit_rad_s: float = 4.0
    source: str = "<defaults>"

    # -- conversions (the one place) ---------------------------------------------------------
    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        return np.rint(np.asarray(self.zero_ticks) + np.asarray(self.direction) * q / RAD_PER_TICK).astype(
            np.int64
        )

    def to_rad(self, ticks: np.ndarray) -> np.ndarray:
        t = np.asarray(ticks, float)
        return np.asarray(self.direction) * (t - np.asarray(self.zero_ticks)) * RAD_PER_TICK

    def vel_to_rad_s(self, units: np.ndarray) -> np.ndarray:
        return np.asarray(self.direction) * np.asarray(units, float) * RAD_S_PER_UNIT

    def rad_s_to_vel(self, v: np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(self.direction) * np.asarray(v, float) / RAD_S_PER_UNIT).astype(np.int64)

    @staticmethod
    def cur_to_amps(units: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(units, float)) * AMP_PER_UNIT

    @staticmethod
    def amps_to_cur(amps: float) -> int:
        return int(round(amps / AMP_PER_UNIT))

    def tick_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) goal ticks per servo: the driver refuses any goal outside them."""
        a, b = self.to_ticks(np.asarray(self.low)), self.to_ticks(np.asarray(self.high))
        return np.minimum(a, b), np.maximum(a, b)

    @property
    def low_array(self) -> np.ndarray:
        return np.asarray(self.low, float)

    @property
    def high_array(self) -> np.ndarray:
        return np.asarray(self.high, float)

    # -- checks ------------------------------------------------------------------------------
    def check(self) -> Calibration:
        src, n = self.source, len(JOINT_LOW)

        def bad(what: str) -> CalibrationError:
            return CalibrationError(f"calibration {src}: {what}")

        for name in ("ids", "zero_ticks", "direction", "low", "high"):
            if len(getattr(self, name)) != n:
                raise bad(f"{name} has {len(getattr(self, name))} entries, the arm has {n} joints")
        if len(set(self.ids)) != n or any(not 0 <= i <= 252 for i in self.ids):
            raise bad(f"ids {list(self.ids)} must be {n} distinct integers in 0..252")
        if any(d not in (1, -1) for d in self.direction):
            raise bad(f"direction {list(self.direction)} must be +1 or -1 per joint")
        for k in range(n):
            lo, hi = self.low[k], self.high[k]
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise bad(f"joint {k + 1}: low {lo} / high {hi} must be finite with low < high")
            if lo < JOINT_LOW[k] - 1e-9 or hi > JOINT_HIGH[k] + 1e-9:
                raise bad(
                    f"joint {k + 1}: limits [{lo:.4f}, {hi:.4f}] rad go beyond the arm's "
                    f"[{JOINT_LOW[k]:.4f}, {JOINT_HIGH[k]:.4f}] rad (robots/arm/model.py)"
                )
            for name, q in (("low", lo), ("high", hi)):
                t = int(self.to_ticks(np.full(n, q))[k])
                if not -MULTI_TURN_MAX <= t <= MULTI_TURN_MAX:
                    raise bad(
                        f"joint {k + 1} {name} {q:.4f} rad is servo tick {t}, outside the goal range "
                        f"+-{MULTI_TURN_MAX} of current-based position mode: fix zero_ticks[{k}] "
                        f"({self.zero_ticks[k]})"
                    )
        for name in ("current_limit_a", "trip_current_a", "velocity_limit_rad_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise bad(f"{name}={v} must be a finite number > 0")
        return self


_KEYS = {
    "ids",
    "zero_ticks",
    "direction",
    "low",
    "high",
    "current_limit_a",
    "trip_current_a",
    "velocity_limit_rad_s",
}


def calibration_from_dict(d: dict[str, Any], source: str = "<dict>") -> Calibration:
    if not isinstance(d, dict):
        raise CalibrationError(f"calibration {source}: expected a JSON object, got {type(d).__name__}")
    if d.get("format", FORMAT) != FORMAT:
        raise CalibrationError(
            f"calibration {source}: format {d.get('format')!r}, this version reads {FORMAT}"
        )
    unknown = sorted(set(d) - _KEYS - {"format", "comment"})
    if unknown:
        raise CalibrationError(f"calibration {source}: unknown field(s) {unknown}; known: {sorted(_KEYS)}")
    kw: dict[str, Any] = {"source": source}
    try:
        for k in ("ids", "direction"):
            if k in d:
                vals = list(d[k])
                if any(isinstance(v, bool) or not isinstance(v, int) for v in vals):
                    raise CalibrationError(f"calibration {source}: {k} {vals} must be integers")
                kw[k] = tuple(vals)
        for k in ("zero_ticks", "low", "high"):
            if k in d:
                kw[k] = tuple(float(v) for v in d[k])
        for k in ("current_limit_a", "trip_current_a", "velocity_limit_rad_s"):
            if k in d:
                kw[k] = float(d[k])
    except (TypeError, ValueError) as e:
        raise CalibrationError(f"calibration {source}: bad value: {e}") from None
    return Calibration(**kw).check()


def load_calibration(path: str | Path | None = None, ids: tuple[int, ...] | None = None) -> Calibration:
    """The calibration in ``path`` (default: the packaged OpenMANIPULATOR-X file), checked; ``ids``
    (the CLI's ``--ids``) replaces the file's IDs."""
    p = Path(path) if path is not None else DEFAULT_FILE
    try:
        d = json.loads(p.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"calibration file {p} not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CalibrationError(f"calibration {p}: cannot read JSON: {e}") from None
    if ids is not None and isinstance(d, dict):
        d = dict(d, ids=list(ids))
    return calibration_from_dict(d, str(p))
