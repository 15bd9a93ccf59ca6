"""Optional dependencies: which ``pip install 'teachbot[EXTRA]'`` provides which import.

The core install is what training and evaluating agents in simulation needs (torch, numpy, scipy,
gymnasium, mujoco, matplotlib, opencv, tensorboard, …). Everything else is an extra, declared in
pyproject.toml; :func:`require` imports one of its modules or fails with the command that
installs it, and ``teachbot`` (cli.py) turns any other missing optional module into the same
message.
"""

from __future__ import annotations

import importlib
from types import ModuleType

# top-level import name -> the extra in pyproject.toml that installs it
EXTRA_OF: dict[str, str] = {
    "ray": "ray",
    "optuna": "optuna",
    "fastapi": "server",
    "uvicorn": "server",
    "pydantic": "server",
    "gymnasium_robotics": "fetch",
    "stable_baselines3": "bench",
    "av": "video",
    "pyarrow": "lerobot",
    "pandas": "lerobot",
    "lerobot": "lerobot",
    "RPi": "pi",
    "gpiozero": "pi",
    "dynamixel_sdk": "dynamixel",
    "pytest": "dev",
}


class MissingExtraError(ImportError):
    """An optional package is not installed; the message names the extra that installs it."""


def install_hint(module: str) -> str | None:
    """``pip install 'teachbot[EXTRA]'`` for a module of an extra, else None."""
    extra = EXTRA_OF.get(module.split(".")[0])
    return f"pip install 'teachbot[{extra}]'" if extra else None


def missing_message(module: str, purpose: str = "") -> str:
    hint = install_hint(module) or f"pip install {module.split('.')[0]}"
    what = f" for {purpose}" if purpose else ""
    return f"the optional package {module.split('.')[0]!r} is needed{what} but not installed: {hint}"


def require(module: str, purpose: str = "") -> ModuleType:
    """Import ``module``; if its package is missing, raise :class:`MissingExtraError` naming the extra."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = (exc.name or module).split(".")[0]
        if missing != module.split(".")[0]:
            raise  # the package is there but one of its own dependencies is not
        raise MissingExtraError(missing_message(module, purpose)) from exc
