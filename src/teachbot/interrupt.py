"""Long phases that show progress and stop cleanly: a tqdm bar and a first-signal stop for rollouts.

:class:`StopOnSignal` is a :class:`teachbot.rollout.Callback` and a context manager: inside it
the first Ctrl-C (SIGINT) or SIGTERM only sets a flag, which :meth:`should_stop` reports after the
present env step, so :func:`teachbot.rollout.rollout` closes the episode and returns; a second
Ctrl-C raises ``KeyboardInterrupt`` as usual. The caller then writes what finished and says so.
Signal handlers can only be set in the main thread; elsewhere (a Ray worker thread) it is inert.

:class:`EpisodeBar` is a tqdm bar over episodes (return of the last one in the postfix).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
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
