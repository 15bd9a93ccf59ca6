"""Long phases that show progress and stop cleanly: a tqdm bar and a first-signal stop for rollouts.

:class:`StopOnSignal` is a :class:`teachbot.rollout.Callback` and a context manager: inside it
the first Ctrl-C (SIGINT) or SIGTERM only sets a flag, which :meth:`should_stop` reports after the
present env step, so :func:`teachbot.rollout.rollout` closes the episode and returns; a second
Ctrl-C raises ``KeyboardInterrupt`` as usual. The caller then writes what finished and says so.
Signal handlers can only be set in the main thread; elsewhere (a Ray worker thread) it is inert.

:func:`interrupt_now` is for phases that stop at once instead (rendering, pre-training): the first
SIGINT or SIGTERM raises ``KeyboardInterrupt`` where the program is, and is remembered, because a
raise that lands inside a finalizer (a GL context's ``__del__`` run by the garbage collector, say)
is printed as "Exception ignored" and lost; such a phase calls :func:`raise_if_signalled` once per
iteration, which raises it again there.

:class:`EpisodeBar` is a tqdm bar over episodes (return of the last one in the postfix).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

from teachbot.rollout import Callback, EpisodeEnd


class StopOnSignal(Callback):
    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # the second Ctrl-C: stop now
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    def should_stop(self) -> bool:
        return self.signal is not None

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        self.last_done = ep.done  # False: the stop cut this episode short

    last_done: bool = True


#: the signals received inside :func:`interrupt_now`, first first
_signalled: list[str] = []


@contextlib.contextmanager
def interrupt_now() -> Iterator[None]:
    """Inside: the first SIGINT or SIGTERM raises ``KeyboardInterrupt`` at once, and
    :func:`raise_if_signalled` raises it again if that raise was swallowed (see the module docstring).
    The previous handlers come back on leaving. Inert outside the main thread."""

    def handler(signum: int, frame: FrameType | None) -> None:
        _signalled.append(signal.Signals(signum).name)
        raise KeyboardInterrupt

    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, handler)
    _signalled.clear()
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _signalled.clear()


def raise_if_signalled() -> None:
    """``KeyboardInterrupt`` if a signal came inside :func:`interrupt_now` (a no-op otherwise): call it
    once per iteration of a long loop, so a stop whose first raise was lost still stops."""
    if _signalled:
        raise KeyboardInterrupt(f"{_signalled[0]} received")


class StopWhen(Callback):
    """Stop a rollout after the step at which ``predicate()`` turns true (e.g. the trainer's stop flag)."""

    def __init__(self, predicate: Callable[[], bool]):
        self.predicate = predicate

    def should_stop(self) -> bool:
        return bool(self.predicate())


class EpisodeBar(Callback):
    """tqdm over ``total`` episodes."""

    def __init__(self, total: int, desc: str, disable: bool = False, leave: bool = True):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=desc, unit="ep", disable=disable, leave=leave)

    def on_episode_end(self, ep: EpisodeEnd) -> None:
        self.bar.set_postfix(ret=f"{ep.ret:.3g}", refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
