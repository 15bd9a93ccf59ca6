"""The safety layer every env uses, sim or real (Teaching Real Robots §2.3).

It stands between an agent's action and the robot driver:

* :func:`validate_action` rejects NaN/inf, wrong shapes and wrong dtypes with a clear
  :class:`InvalidActionError` *before* anything reaches a motor;
* :meth:`SafetyLayer.filter` turns a desired target into a safe one: clipped to the position
  limits and to at most ``max_delta`` away from the present position;
* :meth:`SafetyLayer.check_effort` trips a **lockdown** when a current/effort reading exceeds its
  limit (the episode ends with a safe stop, like the current lockdown in Teaching Real Robots);
* :meth:`SafetyLayer.estop` latches an emergency stop: every later command raises
  :class:`EmergencyStop` until :meth:`SafetyLayer.reset_estop`;
* :meth:`SafetyLayer.check_path` checks a commanded **path** (the waypoints a driver or server
  interpolates, :func:`interpolate`), not only its end: every waypoint finite, inside the limits,
  and no step longer than ``max_delta``.

What it guarantees: every target :meth:`~SafetyLayer.filter` returns is finite, inside
``[low, high]`` and within ``max_delta`` of the present position (or, from a position outside
the limits, a step back towards them). The limits are a box, which is convex, so the straight
joint-space path from an in-limit position to a filtered target stays in the limits too; a
driver that interpolates differently must pass its waypoints through :meth:`check_path`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces


class SafetyError(RuntimeError):
    """Base class of safety-layer refusals."""


class InvalidActionError(ValueError):
    """An action is NaN/inf, has the wrong shape or is outside the action space."""


class EmergencyStop(SafetyError):
    """The emergency stop is latched; nothing moves until it is reset."""


def validate_action(action: object, space: spaces.Space, *, clip: bool = True) -> np.ndarray:
    """Return ``action`` as an array valid for ``space`` or raise InvalidActionError.

    Box actions outside the bounds are clipped when ``clip`` (agents' noise can overshoot) but
    NaN/inf and wrong shapes are always refused. Discrete actions must be integers in range.
    """
    if isinstance(space, spaces.Discrete):
        a = np.asarray(action)
        if a.shape not in ((), (1,)) or not np.issubdtype(a.dtype, np.integer):
            if (
                a.shape in ((), (1,))
                and np.issubdtype(a.dtype, np.floating)
                and np.isfinite(a).all()
                and float(a.reshape(-1)[0]).is_integer()
            ):
                a = a.astype(np.int64)
            else:
                raise InvalidActionError(f"action {action!r}: expected one integer in [0, {space.n})")
        v = int(a.reshape(-1)[0])
        if not (space.start <= v < space.start + space.n):
            raise InvalidActionError(f"action {v}: outside [{space.start}, {space.start + space.n})")
        return np.asarray(v, dtype=np.int64)
    if isinstance(space, spaces.Box):
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidActionError(f"action {action!r}: not numeric") from None
        if a.shape != space.shape:
            raise InvalidActionError(f"action has shape {a.shape}, expected {space.shape}")
        if not np.isfinite(a).all():
            raise InvalidActionError(f"action {np.array2string(a, precision=3)} contains NaN or inf")
        if clip:
            a = np.clip(a, space.low, space.high)
        elif not space.contains(a.astype(space.dtype)):
            raise InvalidActionError(f"action {a} outside [{space.low}, {space.high}]")
        return a.astype(space.dtype)
    raise InvalidActionError(f"unsupported action space {space}")


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of one robot. Arrays are per joint/axis.

    low, high: position (or joint-angle) limits of any commanded target.
    max_delta: the largest change of a target from the present position in one command.
    effort_limit: |current| or |effort| above which the robot locks down (None: no check).
    """

    low: np.ndarray
    high: np.ndarray
    max_delta: np.ndarray
    effort_limit: np.ndarray | None = None

    def __post_init__(self) -> None:
        low, high = np.asarray(self.low, float), np.asarray(self.high, float)
        if low.shape != high.shape or not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ValueError(f"SafetyLimits: low {low} and high {high} must be finite, of the same shape")
        if np.any(low > high):
            raise ValueError(f"SafetyLimits: low {low} must be <= high {high} with the same shape")
        md = np.asarray(self.max_delta, float)
        if md.shape not in ((), low.shape) or not np.isfinite(md).all() or np.any(md <= 0):
            raise ValueError(f"SafetyLimits: max_delta {self.max_delta} must be finite and > 0")
        if self.effort_limit is not None:
            el = np.asarray(self.effort_limit, float)
            if el.shape not in ((), low.shape) or np.isnan(el).any() or np.any(el <= 0):
                raise ValueError(f"SafetyLimits: effort_limit {self.effort_limit} must be > 0")


class SafetyLayer:
    """Filters commands against :class:`SafetyLimits`, detects lockdowns, latches e-stop."""

    def __init__(self, limits: SafetyLimits):
        self.limits = limits
        self.lockdown = False
        self.estopped = False
        self.commands = 0
        self.clipped = 0  # commands the filter had to change (informational, not violations)
        self.lockdown_reason = ""

    def filter(self, target: np.ndarray, current: np.ndarray) -> np.ndarray:
        """A safe target: finite, within limits, within max_delta of ``current``."""
        if self.estopped:
            raise EmergencyStop("emergency stop is latched; call reset_estop() after checking the robot")
        if self.lockdown:
            raise SafetyError(f"robot is locked down ({self.lockdown_reason}); reset the episode first")
        t = np.asarray(target, dtype=np.float64)
        c = np.asarray(current, dtype=np.float64)
        if t.shape != self.limits.low.shape or not np.isfinite(t).all():
            raise InvalidActionError(
                f"target {t} has wrong shape or is not finite (limits shape {self.limits.low.shape})"
            )
        if not np.isfinite(c).all():
            raise SafetyError(f"robot reports non-finite state {c}; refusing to move")
        lo = np.maximum(self.limits.low, c - self.limits.max_delta)
        hi = np.minimum(self.limits.high, c + self.limits.max_delta)
        lo = np.minimum(lo, self.limits.high)  # present state outside limits: move back towards them
        hi = np.maximum(hi, self.limits.low)
        # ufuncs instead of np.clip / np.allclose (same results: this runs on every env step)
        safe = np.minimum(np.maximum(t, lo), hi)
        safe = np.minimum(np.maximum(safe, self.limits.low), self.limits.high)
        self.commands += 1
        if (np.abs(safe - t) > 1e-8 + 1e-5 * np.abs(t)).any():  # == not np.allclose(safe, t)
            self.clipped += 1
        return safe

    def check_path(self, path: np.ndarray, current: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Check every waypoint of a commanded path (T, n) from ``current``: finite, inside the
        limits, each step at most ``max_delta``. Returns the path; raises naming the first bad one."""
        if self.estopped:
            raise EmergencyStop("emergency stop is latched; call reset_estop() after checking the robot")
        p = np.asarray(path, dtype=np.float64)
        n = self.limits.low.shape
        if p.ndim != 2 or p.shape[1:] != n:
            raise InvalidActionError(f"path has shape {p.shape}, expected (T, {n[0] if n else 1})")
        c = np.asarray(current, dtype=np.float64)
        if c.shape != n or not np.isfinite(c).all():
            raise SafetyError(f"robot reports non-finite or wrong-shape state {c}; refusing to move")
        prev = c
        for k, w in enumerate(p):
            if not np.isfinite(w).all():
                raise InvalidActionError(f"path waypoint {k} {w} is not finite")
            if not self.within_limits(w, tol):
                raise SafetyError(f"path waypoint {k} {np.round(w, 4).tolist()} outside the joint limits")
            if np.any(np.abs(w - prev) > self.limits.max_delta + tol):
                raise SafetyError(f"path step {k} moves {np.round(np.abs(w - prev), 4).tolist()} > max_delta")
            prev = w
        return p

    def within_limits(self, target: np.ndarray, tol: float = 1e-9) -> bool:
        t = np.asarray(target)
        return bool(np.all(t >= self.limits.low - tol) and np.all(t <= self.limits.high + tol))

    def check_effort(self, effort: np.ndarray | None) -> bool:
        """True (and latch a lockdown) when any |effort| exceeds the limit, or it is not finite."""
        if effort is None or self.limits.effort_limit is None:
            return False
        e = np.asarray(effort, dtype=np.float64)
        bad = ~np.isfinite(e) | (np.abs(e) > self.limits.effort_limit)
        if bad.any():
            self.lockdown = True
            idx = np.flatnonzero(bad).tolist()
            self.lockdown_reason = f"effort {np.round(e[idx], 3).tolist()} over limit on joints {idx}"
            return True
        return False

    def reset(self) -> None:
        """Clear the lockdown at an episode reset (the e-stop stays latched)."""
        self.lockdown = False
        self.lockdown_reason = ""

    def estop(self) -> None:
        self.estopped = True

    def reset_estop(self) -> None:
        self.estopped = False


def interpolate(current: np.ndarray, target: np.ndarray, max_step: float | np.ndarray) -> np.ndarray:
    """Waypoints (T, n) from ``current`` to ``target`` moving each joint at most ``max_step`` per
    waypoint (what a speed-limited servo loop commands: speed x control period); the last is
    ``target``. Each joint moves monotonically, so the path stays in any box holding both ends."""
    c, t = np.asarray(current, dtype=np.float64), np.asarray(target, dtype=np.float64)
    ms = np.asarray(max_step, dtype=np.float64)
    if not (np.isfinite(c).all() and np.isfinite(t).all() and np.isfinite(ms).all()) or np.any(ms <= 0):
        raise InvalidActionError(
            f"interpolate: current {c}, target {t}, max_step {ms} must be finite, step > 0"
        )
    k = max(1, int(np.ceil(np.max(np.abs(t - c) / ms) - 1e-12)))
    steps = np.arange(1, k + 1)[:, None] * ms
    path = c + np.clip(t - c, -steps, steps)
    path[-1] = t  # exactly: c + (t - c) can differ from t in the last bit (found by hypothesis)
    return path
