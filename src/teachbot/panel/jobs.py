"""Long work started from the page -- ``teach``, ``train``, ``deploy`` -- as child processes.

A :class:`Job` runs ``python -m teachbot.cli ARGS`` (the very command a person would type) with its
output folder inside the panel's folder. A thread reads its output (progress bars write ``\\r``;
both ends of a line count), keeps the last lines and the newest percentage, and the page reads
:meth:`Job.progress`: the status, those lines, and the learning curve from the run's
``episodes.csv`` / ``eval.csv`` (found anywhere under the job's folder) as it grows, then the
report. Training runs in its own process, so the panel -- and its Stop button -- stay responsive
whatever the training does. :meth:`Job.cancel` sends Ctrl-C (SIGINT: ``train`` checkpoints,
``deploy`` stops the robot and closes its episode), then kills it after ``grace_s``.
"""

from __future__ import annotations

import collections
import csv
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

PERCENT = re.compile(r"(\d{1,3})%\|")
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")  # progress bars move the cursor


class Job:
    def __init__(self, kind: str, args: list[str], out: Path, root: Path, cwd: Path):
        self.kind, self.args, self.out, self.root, self.cwd = kind, list(args), Path(out), Path(root), cwd
        self.lines: collections.deque[str] = collections.deque(maxlen=200)
        self.percent: float | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.started = time.time()
        self.ended: float | None = None
        self.returncode: int | None = None
        self.cancelled = False
        self._reader: threading.Thread | None = None
        self._files: dict[str, Any] | None = None
        self._files_t = 0.0
        self._final = False

    @property
    def running(self) -> bool:
        return self.proc is not None and self.returncode is None

    def start(self) -> Job:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        cmd = [sys.executable, "-m", "teachbot.cli", *self.args]
        self.lines.append("$ teachbot " + " ".join(self.args))
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # a Ctrl-C in the panel's terminal does not reach it twice
        )
        self._reader = threading.Thread(target=self._read, name=f"panel-job-{self.kind}", daemon=True)
        self._reader.start()
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        buf = b""
        while True:
            chunk = self.proc.stdout.read1(4096)  # type: ignore[attr-defined]
            if not chunk:
                break
            buf += chunk
            *parts, buf = re.split(rb"[\r\n]", buf)
            for p in parts:
                self._line(p.decode("utf-8", "replace"))
        if buf:
            self._line(buf.decode("utf-8", "replace"))
        self.returncode = self.proc.wait()
        self.ended = time.time()
        self.lines.append(f"[exit code {self.returncode}]")

    def _line(self, text: str) -> None:
        text = ANSI.sub("", text).strip()
        if not text:
            return
        m = PERCENT.search(text)
        if m:
            self.percent = float(m.group(1))
            if self.lines and PERCENT.search(self.lines[-1]):
                self.lines[-1] = text  # one line per progress bar, updated in place
                return
        self.lines.append(text[:400])

    def freeze(self) -> None:
        """Pause the process at once (SIGSTOP): it sends nothing more until :meth:`cancel`."""
        if self.running and self.proc is not None:
            try:
                os.killpg(self.proc.pid, signal.SIGSTOP)
            except ProcessLookupError:
                pass

    def cancel(self, grace_s: float = 5.0) -> None:
        """Ctrl-C (SIGINT, and SIGCONT should it be paused), then SIGKILL after ``grace_s``."""
        if not self.running or self.proc is None:
            return
        self.cancelled = True
        try:
            os.killpg(self.proc.pid, signal.SIGINT)
            os.killpg(self.proc.pid, signal.SIGCONT)
        except ProcessLookupError:
            return

        def later() -> None:
            assert self.proc is not None
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass

        threading.Thread(target=later, daemon=True).start()

    def wait(self, timeout: float | None = None) -> int | None:
        if self.proc is not None:
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                return None
        if self._reader is not None:
            self._reader.join(timeout)
        return self.returncode

    # -- what the page shows ---------------------------------------------------------------------
    def _csv(self, name: str) -> list[dict[str, str]]:
        rows: list[dict[str, str]] = []
        if not self.out.exists():
            return rows
        for p in sorted(self.out.rglob(name))[:4]:
            try:
                with p.open(newline="") as f:
                    rows += [r for r in csv.DictReader(f) if None not in r.values()]
            except OSError:
                continue
        return rows

    def curve(self) -> dict[str, list[list[float]]]:
        def pts(rows: list[dict[str, str]], key: str) -> list[list[float]]:
            out = []
            for r in rows:
                try:
                    x, y = float(r["step"]), float(r[key])
                except (KeyError, ValueError):
                    continue
                if math.isfinite(x) and math.isfinite(y):  # JSON has no NaN
                    out.append([x, y])
            return out[-500:]

        return {
            "return": pts(self._csv("episodes.csv"), "return"),
            "success": pts(self._csv("eval.csv"), "success_rate"),
        }

    def report(self) -> str | None:
        """The report's path relative to the panel's folder (the top-most report.md)."""
        if not self.out.exists():
            return None
        found = sorted(self.out.rglob("report.md"), key=lambda p: len(p.parts))
        return str(found[0].relative_to(self.root)) if found else None

    def progress(self) -> dict[str, Any]:
        """What the page shows; the curve and report are read from disk at most once a second."""
        now = time.monotonic()
        if self._files is None or now - self._files_t > 1.0 or (not self.running and not self._final):
            self._final = not self.running
            self._files = {"curve": self.curve(), "report": None if self.running else self.report()}
            self._files_t = now
        status = (
            "running"
            if self.running
            else (
                "cancelled"
                if self.cancelled
                else ("done" if self.returncode == 0 else f"failed (exit code {self.returncode})")
            )
        )
        return {
            "kind": self.kind,
            "status": status,
            "running": self.running,
            "percent": 100.0 if self.returncode == 0 else self.percent,
            "lines": list(self.lines)[-25:],
            "curve": self._files["curve"],
            "report": self._files["report"],
            "out": str(self.out.relative_to(self.root)),
            "seconds": round((self.ended or time.time()) - self.started, 1),
        }


def find_run(folder: Path) -> Path | None:
    """The run directory holding a trained policy under ``folder`` (config.json + checkpoint)."""
    for cfg in sorted(Path(folder).rglob("config.json"), key=lambda p: len(p.parts)):
        if (cfg.parent / "checkpoints" / "last.pt").is_file():
            return cfg.parent
    return None
