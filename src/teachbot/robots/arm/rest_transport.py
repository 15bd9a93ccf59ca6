"""An httpx transport whose requests end at a deadline: connect, headers and body together.

httpx's timeouts are per socket operation: a server that sends its response headers (or body) one
byte every second never trips a 2 s read timeout, so one call could block for minutes. Here every
socket operation of a request made inside :func:`deadline` is given at most the time left until
that deadline (and one started after it raises at once), so the whole request -- connect, sending,
the status line, the headers and every body chunk -- ends within it. Outside :func:`deadline` the
transport behaves as httpx's own. The deadline is per thread (a stop sent from a watchdog thread
keeps its own).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

import httpcore
import httpx

_local = threading.local()


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Requests made by this thread inside the block end within ``seconds`` from now."""
    prev = getattr(_local, "t_end", None)
    _local.t_end = time.monotonic() + float(seconds)
    try:
        yield
    finally:
        _local.t_end = prev


def _left(timeout: float | None) -> float | None:
    t_end = getattr(_local, "t_end", None)
    if t_end is None:
        return timeout
    left = t_end - time.monotonic()
    return left if timeout is None else min(timeout, left)


class _DeadlineStream(httpcore.NetworkStream):
    def __init__(self, inner: httpcore.NetworkStream):
        self.inner = inner

    def read(self, max_bytes: int, timeout: float | None = None) -> bytes:
        t = _left(timeout)
        if t is not None and t <= 0:
            raise httpcore.ReadTimeout("the request's deadline passed while reading the reply")
        return self.inner.read(max_bytes, t)

    def write(self, buffer: bytes, timeout: float | None = None) -> None:
        t = _left(timeout)
        if t is not None and t <= 0:
            raise httpcore.WriteTimeout("the request's deadline passed while sending it")
        self.inner.write(buffer, t)

    def close(self) -> None:
        self.inner.close()

    def start_tls(
        self, ssl_context: Any, server_hostname: str | None = None, timeout: float | None = None
    ) -> Any:
        return _DeadlineStream(self.inner.start_tls(ssl_context, server_hostname, _left(timeout)))

    def get_extra_info(self, info: str) -> Any:
        return self.inner.get_extra_info(info)


class _DeadlineBackend(httpcore.NetworkBackend):
    def __init__(self) -> None:
        self.inner = httpcore.SyncBackend()

    def connect_tcp(
        self,
        host: str,
        port: int,
        timeout: float | None = None,
        local_address: str | None = None,
        socket_options: Iterable[Any] | None = None,
    ) -> httpcore.NetworkStream:
        t = _left(timeout)
        if t is not None and t <= 0:
            raise httpcore.ConnectTimeout("the request's deadline passed before connecting")
        return _DeadlineStream(self.inner.connect_tcp(host, port, t, local_address, socket_options))

    def connect_unix_socket(
        self, path: str, timeout: float | None = None, socket_options: Iterable[Any] | None = None
    ) -> httpcore.NetworkStream:
        return _DeadlineStream(self.inner.connect_unix_socket(path, _left(timeout), socket_options))

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)


def deadline_transport(verify: bool = True) -> httpx.HTTPTransport:
    """httpx's transport over a network backend that honours :func:`deadline`."""
    tr = httpx.HTTPTransport(verify=verify)
    old = tr._pool  # httpx builds its pool without a way to pass a network backend
    tr._pool = httpcore.ConnectionPool(
        ssl_context=getattr(old, "_ssl_context", None),
        network_backend=_DeadlineBackend(),
    )
    return tr
