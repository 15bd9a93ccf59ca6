"""The one plugin mechanism: a registry of envs, agents, robots and experiments.

Modules register a factory with a decorator::

    @register("env", "arm-reach", description="4-joint arm reaching a 3-D goal")
    def make_arm_reach(**kwargs) -> gymnasium.Env: ...

and users build them by name with :func:`make`. Plugins are discovered by importing every module
under ``teachbot.envs``, ``teachbot.agents``, ``teachbot.robots`` and ``teachbot.experiments``
(lazily, the first time a kind is asked for), so adding a file is all a new plugin needs.
Every env is also registered with gymnasium as ``teachbot/<CamelName>-v0``.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

Kind = Literal["env", "agent", "robot", "experiment"]
KINDS: tuple[Kind, ...] = ("env", "agent", "robot", "experiment")
_PACKAGES: dict[Kind, str] = {
    "env": "teachbot.envs",
    "agent": "teachbot.agents",
    "robot": "teachbot.robots",
    "experiment": "teachbot.experiments",
}


class UnknownNameError(KeyError):
    """Raised for a name nobody registered; the message lists the known names."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain
        return str(self.args[0])


@dataclass(frozen=True)
class Entry:
    kind: Kind
    name: str
    factory: Callable[..., Any]
    description: str
    gym_id: str | None = None


_REGISTRY: dict[Kind, dict[str, Entry]] = {k: {} for k in KINDS}
_LOADED: set[Kind] = set()


def gym_id_for(name: str) -> str:
    """``arm-reach`` -> ``teachbot/ArmReach-v0``."""
    camel = "".join(part[:1].upper() + part[1:] for part in name.replace("_", "-").split("-"))
    return f"teachbot/{camel}-v0"


def register(kind: Kind, name: str, description: str = "") -> Callable[[Any], Any]:
    """Decorator registering ``factory`` under ``name``. Re-registering a name is an error."""
    if kind not in KINDS:
        raise ValueError(f"unknown registry kind {kind!r}; known kinds: {', '.join(KINDS)}")

    def deco(factory: Any) -> Any:
        existing = _REGISTRY[kind].get(name)
        if existing is not None and existing.factory is not factory:
            if getattr(existing.factory, "__qualname__", None) != getattr(factory, "__qualname__", None):
                raise ValueError(f"{kind} {name!r} is registered twice")
        doc = description or (factory.__doc__ or "").strip().splitlines()[0:1]
        desc = doc if isinstance(doc, str) else (doc[0] if doc else "")
        gid = None
        if kind == "env":
            gid = gym_id_for(name)
            _register_with_gymnasium(gid, name)
        _REGISTRY[kind][name] = Entry(kind, name, factory, desc, gid)
        return factory

    return deco


def _register_with_gymnasium(gid: str, name: str) -> None:
    import gymnasium

    if gid not in gymnasium.registry:
        gymnasium.register(id=gid, entry_point="teachbot.registry:_gym_entry_point", kwargs={"_name": name})


def _gym_entry_point(_name: str, **kwargs: Any) -> Any:
    return make("env", _name, **kwargs)


def load(kind: Kind) -> None:
    """Import every module of ``kind``'s package so their ``@register`` decorators run."""
    if kind in _LOADED:
        return
    _LOADED.add(kind)
    pkg = importlib.import_module(_PACKAGES[kind])
    for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + "."):
        leaf = info.name.rsplit(".", 1)[-1]
        if leaf.startswith("_") or leaf == "base":
            continue
        importlib.import_module(info.name)


def entries(kind: Kind) -> dict[str, Entry]:
    load(kind)
    return dict(sorted(_REGISTRY[kind].items()))


def get(kind: Kind, name: str) -> Entry:
    known = entries(kind)
    if name not in known:
        raise UnknownNameError(f"unknown {kind} {name!r}; known {kind}s: {', '.join(known) or '(none)'}")
    return known[name]


def make(kind: Kind, name: str, **kwargs: Any) -> Any:
    """Build the registered ``kind`` called ``name`` with ``kwargs``."""
    return get(kind, name).factory(**kwargs)


def make_env(name: str, **kwargs: Any) -> Any:
    """A teachbot env by name, or any installed gymnasium id (``FetchReach-v4``, ``Pendulum-v1``)."""
    import gymnasium

    if name in entries("env"):
        return make("env", name, **kwargs)
    if name.startswith("Fetch") or name.startswith("Hand"):
        import gymnasium_robotics

        gymnasium.register_envs(gymnasium_robotics)
    try:
        return gymnasium.make(name, **kwargs)
    except gymnasium.error.Error as exc:
        known = ", ".join(entries("env"))
        raise UnknownNameError(
            f"unknown env {name!r}: not a teachbot env ({known}) and gymnasium says: {exc}"
        ) from exc
