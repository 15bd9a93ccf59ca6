"""The run directory: everything one run produced, so ``eval``, ``--resume`` and ``report`` need
nothing else.

    <run>/config.json         resolved config (env, agent, trainer, overrides, versions)
    <run>/episodes.csv        one row per training episode
    <run>/eval.csv            one row per evaluation
    <run>/tb/                 TensorBoard event files
    <run>/checkpoints/last.pt weights-only checkpoint (agent + trainer state), written atomically
    <run>/buffer.npz          replay buffer (see teachbot.buffers for the format)
    <run>/plots/*.png         learning curves
    <run>/report.md           short report
    <run>/videos/*.mp4, *.png evaluation videos + filmstrips (eval --video, eval_videos; in the marker)
    <run>/run.json            the marker: {"format": 1, "files": [what teachbot wrote]}
    <run>/run.lock            held (an advisory lock) by the process writing the run
    <run>/checkpoints/snapshot.json  the manifest of the last consistent snapshot (see below)

**One snapshot.** The checkpoint, the replay buffer and the logs form one snapshot
(:func:`save_snapshot`): the new checkpoint and buffer are written into ``checkpoints/next/``
first, then the manifest ``checkpoints/snapshot.json`` (step, SHA-256 of both files, the metric
rows logged so far) is written atomically -- the commit point -- and only then are the two files
moved into place. A kill before the commit leaves the previous snapshot untouched (the half-made
``next/`` is discarded on resume); a kill after it is completed on resume (the files are moved in).
``--resume`` (:func:`check_resumable`) checks that the files match the manifest and that no logged
row is missing, and refuses a run that does not, naming the file; the metric rows after the
snapshot's step are dropped (never trained on twice).

**One writer.** A process that writes a run holds ``run.lock`` (:func:`lock_run`, an ``flock``
released when the process ends, however it ends); a second process that tries to train, resume or
``--force`` the same run is refused, naming the holder's pid.

**Never through a link.** teachbot writes and deletes only regular files it wrote, inside the run:
a sub-folder (``plots``, ``tb``, ``videos``, ``checkpoints``) that is a symbolic link is replaced
by a real folder (the link's target is never written to); a file that is a link is replaced, never
written through; ``--force`` deletes only the files the marker lists (and the fixed layout), never
a file a user put there under a teachbot-like name, and never follows a link.

A folder is a run only if it carries ``run.json`` (written by teachbot when it creates the run).
``--force`` (:func:`remove_run`) deletes only the files of the layout above and those listed in
the marker — never anything else a user keeps in the folder — and refuses ``/``, the home folder,
the working folder or any of their parents, and any folder without the marker. ``--out`` into a
non-empty folder that is not a run is refused (:func:`prepare_new_run`); ``--resume`` checks
that it can continue *exactly* (config, checkpoint and buffer all readable) before it writes
anything (:func:`check_resumable`). Errors are :class:`RunDirError` (one line, exit code 2).
"""

from __future__ import annotations

import csv
import fnmatch
import hashlib
import io
import json
import math
import os
import re
import shutil
import threading
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from teachbot.config import ConfigError
from teachbot.io import atomic_write_json, atomic_write_text

MARKER = "run.json"
LOCK = "run.lock"
SNAPSHOT = "checkpoints/snapshot.json"
NEXT = "checkpoints/next"
FORMAT = 1
# what teachbot writes into a run directory under fixed names (relative paths); files with other
# names (TensorBoard's, evaluations', videos) are listed in the marker when written
LAYOUT = (
    MARKER,
    LOCK,
    SNAPSHOT,
    "checkpoints/next/last.pt",
    "checkpoints/next/buffer.npz",
    "config.json",
    "episodes.csv",
    "eval.csv",
    "buffer.npz",
    "report.md",
    "checkpoints/last.pt",
    "plots/learning_curve.png",
)
# sub-folders whose files --force may remove (those of LAYOUT or listed in the marker); a nested
# one before its parent (removed in this order when empty)
SUBDIRS = (NEXT, "checkpoints", "plots", "tb", "videos")
CONFIG_KEYS = ("env", "agent", "env_kwargs", "agent_overrides", "trainer")


class RunDirError(ConfigError):
    """A run directory is missing, foreign, unsafe to touch or unreadable (one line, exit 2)."""


class MetricsCSV:
    """An append-only CSV with a fixed header (new keys extend it by rewriting the file)."""

    def __init__(self, path: Path):
        self.path = path
        self.fields: list[str] = []
        if path.exists():
            rows = self.rows()
            self.fields = list(rows[0].keys()) if rows else []
            with path.open(encoding="utf-8", errors="replace") as f:
                header = f.readline().strip()
            if header:
                self.fields = header.split(",")

    def rows(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        try:
            with self.path.open(newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                rows = []
                for r in reader:
                    if None in r or any(v is None for v in r.values()):
                        continue  # a torn last line from a kill
                    rows.append(r)
                return rows
        except (UnicodeDecodeError, csv.Error) as e:
            raise RunDirError(f"log {str(self.path)!r} is damaged (not a CSV text file): {e}") from None

    def append(self, row: dict[str, Any]) -> None:
        new = [k for k in row if k not in self.fields]
        if new or not self.path.exists():
            old = self.rows()
            self.fields = self.fields + new
            self._rewrite(old)
        if self.path.is_symlink():  # never write through a link: replace it by our own file
            old = self.rows()
            self.path.unlink()
            self._rewrite(old)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        with open(fd, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            w.writerow({k: _fmt(row.get(k, "")) for k in self.fields})
            f.flush()

    def truncate_after(self, step: int, key: str = "step") -> None:
        """Drop rows with ``key`` > step (resuming from a checkpoint taken at ``step``)."""
        try:
            rows = [r for r in self.rows() if r.get(key, "") != "" and float(r[key]) <= step]
        except RunDirError:
            raise
        except ValueError as e:
            raise RunDirError(
                f"log {str(self.path)!r} is damaged (a {key} that is not a number): {e}"
            ) from None
        self._rewrite(rows)

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in self.fields})
        atomic_write_text(self.path, buf.getvalue())


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return v


class RunDir:
    """A run directory. ``create``: make it (or reopen it) and mark it as a run (programmatic
    callers such as experiments pass their own folders; the CLI checks ``--out`` first with
    :func:`prepare_new_run`). Without ``create`` only ``config.json`` is needed (read access:
    eval, report, export)."""

    def __init__(self, path: str | Path, create: bool = True):
        self.path = Path(path)
        self._recorded: set[str] | None = None
        self._create = create
        # created at the first write, not here: a command whose validation fails after this
        # (a bad env or agent value) leaves no half-made folder behind
        if not create and not (self.path / "config.json").is_file():
            raise FileNotFoundError(f"{str(self.path)!r} is not a teachbot run directory (no config.json)")

    def ensure(self) -> Path:
        """Create the run (folder, marker, lock) if this RunDir may; idempotent."""
        if self._create:
            self.path.mkdir(parents=True, exist_ok=True)
            lock_run(self.path)
            if not (self.path / MARKER).is_file():
                write_marker(self.path, [])
            self._create = False
        return self.path

    def subdir(self, name: str) -> Path:
        """``<run>/<name>`` as a real folder inside the run (a symbolic link there is replaced)."""
        self.ensure()
        return real_subdir(self.path, name)

    config_path = property(lambda self: self.path / "config.json")
    checkpoint_path = property(lambda self: self.subdir("checkpoints") / "last.pt")
    buffer_path = property(lambda self: self.path / "buffer.npz")
    plots = property(lambda self: self.subdir("plots"))
    tb = property(lambda self: self.subdir("tb"))
    videos = property(lambda self: self.subdir("videos"))

    def write_config(self, cfg: dict[str, Any]) -> None:
        """Write config.json (unchanged content: left as it is, so a failing command that only
        re-states the config never rewrites it)."""
        self.ensure()
        try:
            same = json.loads(self.config_path.read_text()) == json.loads(json.dumps(cfg, default=str))
        except (OSError, ValueError):
            same = False
        if not same:
            atomic_write_json(self.config_path, cfg)
        self.record("config.json", "checkpoints/last.pt", "buffer.npz", "report.md", SNAPSHOT)

    def record_folder(self, name: str) -> None:
        """Add the regular files now in sub-folder ``name`` (e.g. TensorBoard's) to the marker."""
        d = self.path / name
        if d.is_dir() and not d.is_symlink():
            self.record(
                *sorted(f"{name}/{f.name}" for f in d.iterdir() if f.is_file() and not f.is_symlink())
            )

    def close(self) -> None:
        """The run is written: record TensorBoard's files, release the lock."""
        if (self.path / MARKER).is_file():
            self.record_folder("tb")
        unlock_run(self.path)

    def read_config(self) -> dict[str, Any]:
        return read_config(self.path)

    def csv(self, name: str) -> MetricsCSV:
        self.ensure()
        self.record(f"{name}.csv")
        return MetricsCSV(self.path / f"{name}.csv")

    def record(self, *relpaths: str) -> None:
        """Add files to the marker's list of what teachbot wrote (so --force may remove them)."""
        if not (self.path / MARKER).is_file():
            return  # a read-only (legacy) run: nothing is removed by --force there anyway
        if self._recorded is None:
            self._recorded = set(read_marker(self.path).get("files", []))
        new = [r for r in relpaths if r not in self._recorded]
        if new:
            self._recorded.update(new)
            write_marker(self.path, sorted(self._recorded))


# -- one writer: the run lock ----------------------------------------------------------------------
_LOCKS: dict[str, int] = {}  # resolved run path -> fd of its lock file (this process holds it)
_LOCKS_GUARD = threading.Lock()


def _lock_key(path: Path) -> str:
    return str(path.resolve())


def lock_run(path: str | Path) -> None:
    """Hold ``<run>/run.lock`` for this process (idempotent); RunDirError if another process does.

    An ``flock``: released by the kernel when the process ends, so a killed writer leaves no
    stale lock. The file holds the writer's pid (for the message)."""
    import fcntl

    p = Path(path)
    key = _lock_key(p)
    with _LOCKS_GUARD:
        if key in _LOCKS:
            return
        lf = p / LOCK
        if lf.is_symlink():
            lf.unlink()  # never open a link: our own file instead
        fd = os.open(lf, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
            finally:
                os.close(fd)
            raise RunDirError(
                f"run {str(p)!r} is being written by another teachbot process (pid {holder}); "
                "wait for it to end (or stop it) before training, resuming or --force on this run"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _LOCKS[key] = fd


def unlock_run(path: str | Path) -> None:
    import fcntl

    with _LOCKS_GUARD:
        fd = _LOCKS.pop(_lock_key(Path(path)), None)
    if fd is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


def locked_by_other(path: str | Path) -> bool:
    """Is the run locked by another process right now? (Never blocks; never takes the lock.)"""
    import fcntl

    p = Path(path)
    lf = p / LOCK
    if _lock_key(p) in _LOCKS or not lf.is_file() or lf.is_symlink():
        return False
    fd = os.open(lf, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing drops a lock we took
    return False


# -- never through a link -----------------------------------------------------------------------
def real_subdir(run: str | Path, name: str) -> Path:
    """``run/name`` as a real folder: a symbolic link there is removed (its target untouched) and
    replaced by a folder; a regular file there is an error."""
    d = Path(run) / name
    if d.is_symlink():
        d.unlink()
    if d.exists() and not d.is_dir():
        raise RunDirError(f"{str(d)!r} should be a folder of the run but is a file; move it away")
    d.mkdir(parents=True, exist_ok=True)
    return d


def check_subdirs(run: str | Path) -> None:
    """Before a command writes a run: its sub-folders are folders (or links teachbot will replace),
    so a file where one should be is refused now, not after training (RunDirError naming it)."""
    for name in ("checkpoints", "plots", "tb", "videos"):
        d = Path(run) / name
        if d.exists() and not d.is_symlink() and not d.is_dir():
            raise RunDirError(f"{str(d)!r} should be a folder of the run but is a file; move it away")


def _unlink_link(path: Path) -> None:
    """Before teachbot writes ``path``: a link there is removed, never written through."""
    if path.is_symlink():
        path.unlink()


# -- one snapshot: checkpoint + replay buffer + logs ----------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _rows_upto(path: Path, step: int) -> int:
    try:
        return sum(1 for r in MetricsCSV(path).rows() if r.get("step", "") != "" and float(r["step"]) <= step)
    except RunDirError:
        raise
    except ValueError as e:
        raise RunDirError(f"log {str(path)!r} is damaged (a step that is not a number): {e}") from None


def save_snapshot(
    run: RunDir,
    step: int,
    write_checkpoint: Callable[[Path], Any],
    write_buffer: Callable[[Path], Any] | None,
) -> Path:
    """Write checkpoint + buffer + the logs' row counts as one snapshot (see the module docstring).

    ``write_checkpoint(path)`` / ``write_buffer(path)`` write their file (atomically) at ``path``."""
    root = run.ensure()
    nxt = real_subdir(root, NEXT)
    for f in nxt.iterdir():  # an earlier snapshot that never committed
        f.unlink() if not f.is_dir() or f.is_symlink() else shutil.rmtree(f)
    files = {"checkpoints/last.pt": nxt / "last.pt"}
    if write_buffer is not None:
        files["buffer.npz"] = nxt / "buffer.npz"
        write_buffer(files["buffer.npz"])
    write_checkpoint(files["checkpoints/last.pt"])
    manifest = {
        "format": 1,
        "step": int(step),
        "state": "moving",
        "files": {rel: _sha256(tmp) for rel, tmp in files.items()},
        "rows": {name: _rows_upto(root / f"{name}.csv", step) for name in ("episodes", "eval")},
    }
    run.record(SNAPSHOT, *files)
    atomic_write_json(root / SNAPSHOT, manifest)  # the commit point
    _complete_snapshot(root, manifest)
    return root / SNAPSHOT


def _complete_snapshot(root: Path, manifest: dict[str, Any]) -> None:
    """Move a committed snapshot's files into place (idempotent: a resume finishes a killed move)."""
    nxt = root / NEXT
    for rel in manifest["files"]:
        src = nxt / Path(rel).name
        if src.is_file() and not src.is_symlink():
            dst = root / rel
            real_subdir(root, Path(rel).parent.as_posix()) if Path(rel).parent != Path(".") else None
            _unlink_link(dst)
            os.replace(src, dst)
    if manifest.get("state") != "done":
        atomic_write_json(root / SNAPSHOT, {**manifest, "state": "done"})


def read_snapshot(path: str | Path) -> dict[str, Any] | None:
    """The run's snapshot manifest (None for a run written before manifests existed)."""
    f = Path(path) / SNAPSHOT
    if not f.exists():
        return None
    try:
        m = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise RunDirError(f"snapshot manifest {str(f)!r} is unreadable: {e}") from None
    ok = (
        isinstance(m, dict)
        and isinstance(m.get("step"), int)
        and isinstance(m.get("files"), dict)
        and isinstance(m.get("rows"), dict)
    )
    if not ok:
        raise RunDirError(f"snapshot manifest {str(f)!r} is not a teachbot snapshot manifest")
    return m


def recover_snapshot(path: str | Path) -> dict[str, Any] | None:
    """Complete a committed snapshot (killed while moving its files in) and discard one that never
    committed (killed before its manifest: the previous snapshot stands). Returns the manifest."""
    p = Path(path)
    m = read_snapshot(p)
    if m is None:
        return None
    if m.get("state") != "done":
        _complete_snapshot(p, m)
    nxt = p / NEXT
    if nxt.is_dir() and not nxt.is_symlink():
        for f in nxt.iterdir():
            f.unlink() if not f.is_dir() or f.is_symlink() else shutil.rmtree(f)
    return m


def check_snapshot(path: str | Path, m: dict[str, Any] | None) -> None:
    """The files and logs match the snapshot manifest ``m``, or RunDirError naming what does not
    (a run whose checkpoint and buffer disagree is never trained on)."""
    p = Path(path)
    if m is None:
        return
    for rel, digest in m["files"].items():
        f = p / rel
        if not f.is_file() or f.is_symlink():
            raise RunDirError(f"--resume {str(p)!r}: {rel} of the snapshot at step {m['step']} is missing")
        if _sha256(f) != digest:
            raise RunDirError(
                f"--resume {str(p)!r}: {rel} does not match the snapshot at step {m['step']} (changed or "
                "damaged since it was written); refusing to continue from a checkpoint and buffer "
                "that disagree"
            )
    for name, n in m["rows"].items():
        have = _rows_upto(p / f"{name}.csv", m["step"])
        if have < int(n):
            raise RunDirError(
                f"--resume {str(p)!r}: {name}.csv has {have} rows up to step {m['step']}, the snapshot "
                f"recorded {n}: the log lost rows; refusing to continue"
            )


# -- the marker, --force, --out and --resume ---------------------------------------------------
def _non_empty(p: Path) -> bool:
    return p.is_dir() and any(p.iterdir())


def is_run(path: str | Path) -> bool:
    """True if ``path`` carries a teachbot run marker (a readable ``run.json`` with a format)."""
    m = Path(path) / MARKER
    if not m.is_file():
        return False
    try:
        return isinstance(json.loads(m.read_text()).get("format"), int)
    except (OSError, ValueError, AttributeError):
        return False


def read_marker(path: str | Path) -> dict[str, Any]:
    m = Path(path) / MARKER
    try:
        d = json.loads(m.read_text())
    except (OSError, ValueError) as e:
        raise RunDirError(f"run marker {str(m)!r} is unreadable: {e}") from None
    if not isinstance(d, dict) or not isinstance(d.get("format"), int):
        raise RunDirError(f"run marker {str(m)!r} is not a teachbot run marker")
    if d["format"] > FORMAT:
        raise RunDirError(f"run marker {str(m)!r} has format {d['format']}; this teachbot reads {FORMAT}")
    return d


def write_marker(path: str | Path, files: list[str]) -> None:
    from teachbot import __version__

    atomic_write_json(Path(path) / MARKER, {"format": FORMAT, "teachbot": __version__, "files": files})


def _refuse_unsafe(path: Path, what: str) -> Path:
    """Refuse /, the home folder, the working folder and their parents (whatever they hold)."""
    r = path.resolve()
    for special, name in ((Path.cwd().resolve(), "the working folder"), (Path.home().resolve(), "home")):
        if r == special or r in special.parents:
            raise RunDirError(f"{what} refuses {str(path)!r}: it is {name} or one of its parents")
    if r == Path(r.anchor):
        raise RunDirError(f"{what} refuses {str(path)!r}: it is a filesystem root")
    return r


def _our_tmp(root: Path, f: Path, listed: set[str]) -> bool:
    """A temp file teachbot.io left (``.<name>.<pid>.<random>.tmp``) of a file of the run."""
    m = re.fullmatch(r"\.(.+)\.\d+\.[^.]+\.tmp", f.name)
    if m is None:
        return False
    rel = (f.parent / m.group(1)).relative_to(root).as_posix()
    return rel in listed or any(fnmatch.fnmatchcase(rel, pat) for pat in LAYOUT)


def _through_link(root: Path, d: Path) -> bool:
    """Is sub-folder ``d`` of ``root`` (or a folder between them) a symbolic link?"""
    rel = d.relative_to(root)
    return any((root / q).is_symlink() for q in [rel, *rel.parents] if q != Path("."))


def owned_files(path: str | Path) -> list[Path]:
    """The files of run ``path`` that teachbot wrote: the layout, the marker's list, stale temp files."""
    p = Path(path)
    listed = set(read_marker(p).get("files", [])) if (p / MARKER).is_file() else set()
    out = []
    for d in [p] + [p / s for s in SUBDIRS]:
        if not d.is_dir() or _through_link(p, d):
            continue  # never follow a symlinked sub-folder out of the run
        for f in d.iterdir():
            if f.is_dir() and not f.is_symlink():
                continue
            rel = f.relative_to(p).as_posix()
            if (
                rel in listed
                or any(fnmatch.fnmatchcase(rel, pat) for pat in LAYOUT)
                or _our_tmp(p, f, listed)
            ):
                out.append(f)
    return out


def remove_run(path: str | Path) -> list[Path]:
    """``--force``: delete what teachbot wrote in run ``path``; returns the user files left there."""
    p = Path(path)
    _refuse_unsafe(p, "--force")
    if not p.is_dir():
        return []
    if not is_run(p):
        raise RunDirError(
            f"--force refuses {str(p)!r}: not a teachbot run (no {MARKER}); remove it yourself if you mean it"
        )
    if locked_by_other(p):
        raise RunDirError(f"--force refuses {str(p)!r}: another teachbot process is writing this run")
    files = owned_files(p)
    for f in sorted(files, key=lambda f: f.name == MARKER):  # the marker last: a crash stays a run
        f.unlink(missing_ok=True)
    for s in SUBDIRS:
        d = p / s
        if d.is_symlink():
            d.unlink()  # a link teachbot never made: the link goes, its target stays
        elif d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    unlock_run(p)
    left = sorted(x for x in p.rglob("*") if x.is_file())
    if not left and not any(p.iterdir()):
        p.rmdir()
    return left


def prepare_new_run(out: str | Path, force: bool = False, clear: bool = True) -> Path:
    """Check (and with ``force`` clear) ``out`` before a new run is written there. ``clear=False``:
    every check, nothing removed (a caller that still validates settings clears afterwards)."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise RunDirError(f"--out {str(p)!r} exists and is not a folder")
    if force:
        _refuse_unsafe(p, "--force")
    if p.is_dir():
        check_subdirs(p)  # before --force removes anything
    if is_run(p):
        if not force:
            raise RunDirError(
                f"{str(p)!r} already holds a teachbot run; use --resume {p}, another --out, or --force "
                "(removes only what teachbot wrote there)"
            )
        if clear:
            remove_run(p)
    elif _non_empty(p):
        legacy = " (it has a config.json but no run marker)" if (p / "config.json").exists() else ""
        raise RunDirError(
            f"--out {str(p)!r} is a non-empty folder that is not a teachbot run{legacy}; "
            "refusing to write into it" + (" or delete it" if force else "") + ": choose another --out"
        )
    return p


def read_config(path: str | Path) -> dict[str, Any]:
    """A run's config.json, checked: RunDirError naming the file if it is missing or corrupt."""
    f = Path(path) / "config.json"
    try:
        cfg = json.loads(f.read_text())
    except FileNotFoundError:
        raise RunDirError(f"{str(Path(path))!r} is not a teachbot run directory (no config.json)") from None
    except (OSError, ValueError) as e:
        raise RunDirError(f"run config {str(f)!r} is corrupt: {e}") from None
    missing = [k for k in CONFIG_KEYS if not isinstance(cfg, dict) or k not in cfg]
    if missing:
        raise RunDirError(f"run config {str(f)!r} lacks {', '.join(missing)}")
    for key, kind in (
        ("env", str),
        ("agent", str),
        ("env_kwargs", dict),
        ("agent_overrides", dict),
        ("trainer", dict),
    ):
        if not isinstance(cfg[key], kind):
            what = "a name (text)" if kind is str else "an object"
            raise RunDirError(
                f"run config {str(f)!r}: {key} is {type(cfg[key]).__name__} {str(cfg[key])[:40]}, not {what} "
                "(config.json edited?)"
            )
    return cfg


def check_resumable(path: str | Path) -> dict[str, Any]:
    """Before ``--resume`` writes anything: the run can continue exactly, or RunDirError says why.

    A run killed before its first checkpoint is refused (continuing would restart at step 0 and
    duplicate its rows). A run made before the marker existed (config.json + checkpoint) is
    adopted: the marker is written with the layout's files."""
    p = Path(path)
    if not p.is_dir():
        raise RunDirError(f"--resume {str(p)!r}: no such run directory")
    cfg = read_config(p)
    if (p / MARKER).is_file() or (p / "checkpoints" / "last.pt").is_file():
        lock_run(p)  # one writer: a second --resume of the same run is refused here
    check_subdirs(p)
    snap = recover_snapshot(p)
    ck = p / "checkpoints" / "last.pt"
    if not ck.is_file():
        raise RunDirError(
            f"--resume {str(p)!r}: no checkpoint ({ck.relative_to(p)}); the run stopped before its first "
            "checkpoint and cannot continue exactly: start it again with --force"
        )
    if cfg["trainer"].get("save_buffer", True):
        buf = p / "buffer.npz"
        if not buf.is_file():
            raise RunDirError(f"--resume {str(p)!r}: the replay buffer {str(buf)!r} is missing")
        try:
            with zipfile.ZipFile(buf) as z:
                bad = z.testzip()
        except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
            raise RunDirError(f"replay buffer {str(buf)!r} is truncated or corrupt: {e}") from None
        if bad is not None:
            raise RunDirError(f"replay buffer {str(buf)!r} is corrupt (member {bad!r})")
    check_snapshot(p, snap)
    if not is_run(p):
        if (p / MARKER).exists():
            read_marker(p)  # raises with the reason
        write_marker(p, sorted(f.relative_to(p).as_posix() for f in owned_files(p)))
    return cfg


def check_experiment_out(out: str | Path, force: bool = False) -> Path:
    """Before an experiment writes into ``out``: refuse a folder holding an earlier run's seeds
    (their results would mix into the new report) or any other non-empty folder. ``force`` removes
    the earlier experiment's files (experiment.json, summary/cluster json, report.md, plots/*.png,
    seeds/*/result.json) — nothing else."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise RunDirError(f"--out {str(p)!r} exists and is not a folder")
    if not _non_empty(p):
        return p
    if not (p / "experiment.json").is_file():
        raise RunDirError(
            f"--out {str(p)!r} is a non-empty folder that is not an experiment: choose another --out"
        )
    seeds = sorted(p.glob("seeds/*/result.json"))
    if not seeds:
        return p
    if not force:
        raise RunDirError(
            f"--out {str(p)!r} holds an earlier run's results ({len(seeds)} seeds); use another --out or "
            "--force (removes only the experiment's own files)"
        )
    _refuse_unsafe(p, "--force")
    for d in sorted(p.glob("seeds/**/"), reverse=True):
        if is_run(d):
            remove_run(d)  # the seeds' own training runs: only what teachbot wrote
    for f in seeds + [p / n for n in ("experiment.json", "summary.json", "cluster.json", "report.md")]:
        f.unlink(missing_ok=True)
    for f in p.glob("plots/*.png"):
        f.unlink()
    for d in sorted(p.glob("seeds/*"), reverse=True) + [p / "seeds", p / "plots"]:
        if d.is_dir() and not any(d.iterdir()):
            os.rmdir(d)
    return p
