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
    lease: str = "POST /lease"  # the control lease (a server that answers 404 has none)
    lease_release: str = "POST /lease/release"
    lease_header: str = "X-Lease"
    positions_key: str = "positions"
    velocities_key: str = "velocities"  # missing in a reply -> zeros
    currents_key: str = "currents"  # missing -> efforts None (no current lockdown possible)
    gripper_key: str = "gripper"
    moving_key: str = "moving"
    error_key: str = "error"
    recent_ids_key: str = "recent_ids"  # ids of moves the server accepted (for de-duplication)
    outcomes_key: str = "outcomes"  # each recent move's own outcome by id (absent: not checked)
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
    lease: bool = True  # take the server's control lease at connect (one commander at a time)
    lease_ttl_s: float = 10.0  # silence after which the server lets our lease lapse
    lease_wait_s: float = 0.0  # wait this long for another client's lease to end (0: refuse at once)
    client_name: str | None = None  # shown to other clients (default "rest-arm@HOST pid N")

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
        check(
            is_finite_number(self.lease_ttl_s) and 0.5 <= self.lease_ttl_s <= 300,
            "lease_ttl_s",
            self.lease_ttl_s,
            "must be in [0.5, 300] s",
        )
        check(
            is_finite_number(self.lease_wait_s) and 0 <= self.lease_wait_s <= 3600,
            "lease_wait_s",
            self.lease_wait_s,
            "must be in [0, 3600] s",
        )
        n = self.client_name
        check(
            n is None or (isinstance(n, str) and 1 <= len(n) <= 64 and n.isascii() and n.isprintable()),
            "client_name",
            n,
            "must be 1-64 printable ASCII characters",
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
