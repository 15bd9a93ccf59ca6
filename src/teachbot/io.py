"""Atomic file writes: temp file in the same directory, fsync, rename. A kill at any moment leaves
either the old file or the new one, never a torn one.

The new file gets the mode an ordinary ``open()`` would give it (``0o666`` less the umask, or the
old file's mode when it replaces one), not ``mkstemp``'s 0600. The temp file is removed on any
exception; one left by a killed process (``.<name>.<pid>.*.tmp`` of a pid that is not alive, or an
older unnamed one) is removed by the next write of the same file."""

from __future__ import annotations

import io
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask is process-wide and racy across threads)
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


STALE_S = 600.0  # an unnamed temp file this old is an orphan


def clean_stale_tmp(path: str | Path) -> int:
    """Remove temp files of ``path`` left by killed writers; returns how many were removed."""
    path = Path(path)
    n = 0
    try:
        entries = list(path.parent.glob(f".{glob_escape(path.name)}.*.tmp"))
    except OSError:
        return 0
    now = time.time()
    for t in entries:
        parts = t.name[len(path.name) + 2 : -4].split(".")
        pid = int(parts[0]) if len(parts) >= 2 and parts[0].isdigit() else None
        try:
            stale = not _pid_alive(pid) if pid is not None else now - t.stat().st_mtime > STALE_S
            if stale and pid != os.getpid():
                t.unlink()
                n += 1
        except OSError:
            continue
    return n


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_tmp(path)
    try:
        mode = path.stat().st_mode & 0o7777
    except OSError:
        mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), mode)
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    def w(f: IO[bytes]) -> None:
        f.write(data)

    return atomic_write(path, w)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def atomic_save_torch(path: str | Path, obj: Any) -> Path:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt or not a teachbot checkpoint."""


def load_torch(path: str | Path) -> Any:
    """Load a checkpoint without running code (``weights_only=True``); corrupt files raise CheckpointError."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for truncated / foreign files
        lines = [x.strip() for x in str(e).splitlines() if x.strip()]
        why = next((x for x in lines if "error" in x.lower()), lines[0] if lines else type(e).__name__)
        raise CheckpointError(
            f"checkpoint {str(p)!r} is corrupt or not a weights-only checkpoint: {why[:200]}"
        ) from None


def atomic_savez(path: str | Path, **arrays: Any) -> Path:
    import numpy as np

    def w(f: IO[bytes]) -> None:
        np.savez(f, **arrays)

    return atomic_write(path, w)
