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
import io
import json
import math
import os
import zipfile
from pathlib import Path
from typing import Any

from teachbot.config import ConfigError
from teachbot.io import atomic_write_json, atomic_write_text

MARKER = "run.json"
FORMAT = 1
# what teachbot writes into a run directory (relative paths, fnmatch patterns)
LAYOUT = (
    MARKER,
    "config.json",
    "episodes.csv",
    "eval.csv",
    "buffer.npz",
    "report.md",
    "eval_*.json",
    "checkpoints/last.pt",
    "plots/learning_curve.png",
    "plots/eval_*.png",
    "tb/events.out.tfevents.*",
)
# sub-folders whose files --force may remove (those of LAYOUT or listed in the marker)
SUBDIRS = ("checkpoints", "plots", "tb", "videos")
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
            with path.open() as f:
                header = f.readline().strip()
            if header:
                self.fields = header.split(",")

    def rows(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            reader = csv.DictReader(f)
            rows = []
            for r in reader:
                if None in r or any(v is None for v in r.values()):
                    continue  # a torn last line from a kill
                rows.append(r)
            return rows

    def append(self, row: dict[str, Any]) -> None:
        new = [k for k in row if k not in self.fields]
        if new or not self.path.exists():
            old = self.rows()
            self.fields = self.fields + new
            self._rewrite(old)
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            w.writerow({k: _fmt(row.get(k, "")) for k in self.fields})
            f.flush()

    def truncate_after(self, step: int, key: str = "step") -> None:
        """Drop rows with ``key`` > step (resuming from a checkpoint taken at ``step``)."""
        rows = [r for r in self.rows() if r.get(key, "") != "" and float(r[key]) <= step]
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
        if create:
            self.path.mkdir(parents=True, exist_ok=True)
            if not (self.path / MARKER).is_file():
                write_marker(self.path, [])
            (self.path / "checkpoints").mkdir(exist_ok=True)
            (self.path / "plots").mkdir(exist_ok=True)
        elif not (self.path / "config.json").is_file():
            raise FileNotFoundError(f"{str(self.path)!r} is not a teachbot run directory (no config.json)")

    config_path = property(lambda self: self.path / "config.json")
    checkpoint_path = property(lambda self: self.path / "checkpoints" / "last.pt")
    buffer_path = property(lambda self: self.path / "buffer.npz")
    plots = property(lambda self: self.path / "plots")
    tb = property(lambda self: self.path / "tb")

    def write_config(self, cfg: dict[str, Any]) -> None:
        atomic_write_json(self.config_path, cfg)
        self.record("config.json", "checkpoints/last.pt", "buffer.npz", "report.md")

    def read_config(self) -> dict[str, Any]:
        return read_config(self.path)

    def csv(self, name: str) -> MetricsCSV:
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


def owned_files(path: str | Path) -> list[Path]:
    """The files of run ``path`` that teachbot wrote: the layout, the marker's list, stale temp files."""
    p = Path(path)
    listed = set(read_marker(p).get("files", [])) if (p / MARKER).is_file() else set()
    out = []
    for d in [p] + [p / s for s in SUBDIRS]:
        if not d.is_dir() or d.is_symlink() and d != p:
            continue  # never follow a symlinked sub-folder out of the run
        for f in d.iterdir():
            if f.is_dir() and not f.is_symlink():
                continue
            rel = f.relative_to(p).as_posix()
            tmp = f.name.startswith(".") and f.name.endswith(".tmp")  # teachbot.io's temp files
            if rel in listed or tmp or any(fnmatch.fnmatchcase(rel, pat) for pat in LAYOUT):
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
    files = owned_files(p)
    for f in sorted(files, key=lambda f: f.name == MARKER):  # the marker last: a crash stays a run
        f.unlink(missing_ok=True)
    for s in SUBDIRS:
        d = p / s
        if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
            d.rmdir()
    left = sorted(x for x in p.rglob("*") if x.is_file())
    if not left and not any(p.iterdir()):
        p.rmdir()
    return left


def prepare_new_run(out: str | Path, force: bool = False) -> Path:
    """Check (and with ``force`` clear) ``out`` before a new run is written there."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise RunDirError(f"--out {str(p)!r} exists and is not a folder")
    if force:
        _refuse_unsafe(p, "--force")
    if is_run(p):
        if not force:
            raise RunDirError(
                f"{str(p)!r} already holds a teachbot run; use --resume {p}, another --out, or --force "
                "(removes only what teachbot wrote there)"
            )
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
