"""A pseudo-terminal served by a thread: the transport the protocol-level fakes share.

:class:`PtyServer` opens a pty pair in raw mode (no echo, no line discipline: a byte pipe like a
UART), serves its master side in a daemon thread and hands out the slave's path (``/dev/pts/N``),
which a serial client (pyserial, dynamixel-sdk's PortHandler) opens like ``/dev/ttyUSB0``. A
subclass writes :meth:`_serve` (its protocol) over :meth:`_chunks` (the bytes that arrive) and
:meth:`_send` (a reply); starting, closing and the context manager are here. Used by
:class:`~teachbot.robots.arm.dynamixel.fake_bus.FakeDynamixelBus` and
:class:`~teachbot.robots.rover.fake.FakeRover`.
"""

from __future__ import annotations

import os
import select
import threading
import tty
from collections.abc import Iterator
from typing import Self


class PtyServer:
    """Start with :meth:`start` (returns the port) or as a context manager; :meth:`close` stops it."""

    thread_name = "fake-pty"

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.master = self.slave = -1
        self.port = ""

    def start(self) -> str:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: a byte pipe like a UART
        self.port = os.ttyname(self.slave)
        self._thread = threading.Thread(target=self._serve, name=self.thread_name, daemon=True)
        self._thread.start()
        return self.port

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def serve_forever(self) -> None:
        """Block until interrupted (the CLI), then close."""
        try:
            while self._thread is not None and self._thread.is_alive():
                self._thread.join(0.5)
        finally:
            self.close()

    def _serve(self) -> None:
        """The protocol, in the serving thread: read :meth:`_chunks`, answer with :meth:`_send`."""
        raise NotImplementedError

    def _chunks(self) -> Iterator[bytes]:
        """The bytes the client writes, as they arrive, until :meth:`close` or the pty goes away."""
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.05)
            if not r:
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            yield data

    def _send(self, data: bytes) -> bool:
        """Write ``data`` to the client; False when the pty is gone (the serving loop then ends)."""
        try:
            os.write(self.master, data)
        except OSError:
            return False
        return True
