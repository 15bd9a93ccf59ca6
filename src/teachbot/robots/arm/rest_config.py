"""Configuration of :class:`teachbot.robots.arm.rest.RestArm`: endpoints / JSON field names and
the client's timeouts, retries and speed, each validated when built (ConfigError naming the field)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from teachbot.config import check


@dataclass(frozen=True)
class RestArmEndpoints:
    """``"METHOD /path"`` of each call and the JSON field names (defaults: the fake arm server's API)."""

    state: str = "GET /state"
    status: str = "GET /status"
    move: str = "POST /move"
    gripper: str = "POST /gripper"
    stop: str = "POST /stop"
    recover: str = "POST /recover"
    positions_key: str = "positions"
    velocities_key: str = "velocities"  # missing in a reply -> zeros
    currents_key: str = "currents"  # missing -> efforts None (no current lockdown possible)
    gripper_key: str = "gripper"
    moving_key: str = "moving"
    error_key: str = "error"
    recent_ids_key: str = "recent_ids"  # ids of moves the server accepted (for de-duplication)
    id_key: str = "id"
    joints_key: str = "joints"
    mode_key: str = "mode"  # "absolute" | "relative"
    speed_key: str = "speed"

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RestArmEndpoints:
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise ValueError(f"unknown REST endpoint field(s) {bad}; known: {sorted(known)}")
        return replace(cls(), **{k: str(v) for k, v in d.items()})

    def route(self, name: str) -> tuple[str, str]:
        method, _, path = getattr(self, name).partition(" ")
        return method.upper(), path


@dataclass(frozen=True)
class RestArmConfig:
    url: str = "http://127.0.0.1:8765"
    token: str | None = None  # sent as "Authorization: Bearer <token>"
    connect_timeout: float = 1.0
    timeout: float = 2.0  # read/write timeout of one call [s]
    read_retries: int = 3
    backoff_s: float = 0.05  # first retry pause; doubles each time
    move_timeout: float = 10.0  # longest a motion may take before a stop is sent [s]
    poll_s: float = 0.05  # longest pause between status polls (they start at 1 ms and double)
    speed: float | None = None  # joint speed [rad/s] sent with moves (None: the arm's default)
    stop_timeout: float = 1.0
    dedup_ids: bool = True  # the server de-duplicates move ids (so a verified-lost move may be resent)
    state_in_status: bool = True  # a status reply with positions is the state when the move ended

    def __post_init__(self) -> None:
        for name in ("connect_timeout", "timeout", "move_timeout", "poll_s", "stop_timeout"):
            v = getattr(self, name)
            check(is_finite_number(v) and v > 0, name, v, "must be a finite number > 0")
        check(
            is_finite_number(self.backoff_s) and self.backoff_s >= 0,
            "backoff_s",
            self.backoff_s,
            "must be >= 0",
        )
        r = self.read_retries
        check(
            isinstance(r, int) and not isinstance(r, bool) and 0 <= r <= 20,
            "read_retries",
            r,
            "must be 0..20",
        )
        sp = self.speed
        check(
            sp is None or (is_finite_number(sp) and sp > 0),
            "speed",
            sp,
            "must be None or a finite number > 0",
        )
        check(
            isinstance(self.url, str) and self.url.startswith(("http://", "https://")),
            "url",
            self.url,
            "must start with http:// or https://",
        )


def is_finite_number(v: Any) -> bool:
    """A real number (not a bool, not a string) that is finite."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


MAX_REPLY = 1 << 20  # bytes: a state reply is < 1 kB; anything bigger is not our arm
