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
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from teachbot.io import atomic_write_json, atomic_write_text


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
    def __init__(self, path: str | Path, create: bool = True):
        self.path = Path(path)
        if create:
            self.path.mkdir(parents=True, exist_ok=True)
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

    def read_config(self) -> dict[str, Any]:
        return json.loads(self.config_path.read_text())

    def csv(self, name: str) -> MetricsCSV:
        return MetricsCSV(self.path / f"{name}.csv")
