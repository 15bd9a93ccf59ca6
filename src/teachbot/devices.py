"""Where torch code runs: ``device = "auto" | "cpu" | "cuda" | "cuda:N"`` in every torch agent's config.

``resolve_device("auto")`` is CUDA when torch sees a GPU, else the CPU; ``TEACHBOT_DEVICE=cpu`` in the
environment pins what "auto" means (CI and the test suite use it to stay on the CPU). An explicit
"cuda" on a machine without one is an error naming the value, never a silent CPU fallback.

Checkpoints are written from CPU copies and read with :func:`load_checkpoint`
(``weights_only=True``, ``map_location`` = the target device), so a run trained on a GPU loads on a
CPU-only machine and the other way round.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

DEVICE_CHOICES = ("auto", "cpu", "cuda")


class DeviceError(ValueError):
    """A device spec that is malformed or names hardware this machine does not have."""


def check_device_spec(spec: str) -> None:
    """Raise :class:`DeviceError` unless ``spec`` is auto, cpu, cuda or cuda:N (for config checks)."""
    s = str(spec)
    if s in DEVICE_CHOICES:
        return
    if s.startswith("cuda:") and s[5:].isdigit():
        return
    raise DeviceError(f"device={spec!r}: must be one of auto, cpu, cuda, cuda:N")


def resolve_device(spec: str | torch.device = "auto") -> torch.device:
    """The torch device for a config value (see the module docstring)."""
    if isinstance(spec, torch.device):
        return spec
    check_device_spec(spec)
    if spec == "auto":
        pinned = os.environ.get("TEACHBOT_DEVICE", "").strip()
        if pinned and pinned != "auto":
            return resolve_device(pinned)
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if spec.startswith("cuda"):
        if not torch.cuda.is_available():
            raise DeviceError(f"device={spec!r}: torch sees no CUDA device here (use 'cpu' or 'auto')")
        index = int(spec[5:]) if ":" in spec else 0
        if index >= torch.cuda.device_count():
            raise DeviceError(f"device={spec!r}: only {torch.cuda.device_count()} CUDA device(s)")
    return torch.device(spec)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Any:
    """``torch.load`` weights-only onto ``device`` (a GPU-written checkpoint loads on a CPU)."""
    return torch.load(Path(path), map_location=resolve_device(device), weights_only=True)


def to_cpu(state: Any) -> Any:
    """A copy of a (nested) state dict with every tensor on the CPU, for device-neutral checkpoints."""
    if isinstance(state, torch.Tensor):
        return state.detach().cpu()
    if isinstance(state, dict):
        return {k: to_cpu(v) for k, v in state.items()}
    if isinstance(state, list | tuple):
        return type(state)(to_cpu(v) for v in state)
    return state


__all__ = [
    "DEVICE_CHOICES",
    "DeviceError",
    "check_device_spec",
    "load_checkpoint",
    "resolve_device",
    "to_cpu",
]
