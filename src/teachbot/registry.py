"""The one plugin mechanism: a registry of envs, agents, robots and experiments.

Modules register a factory with a decorator::

    @register("env", "arm-reach", description="4-joint arm reaching a 3-D goal")
    def make_arm_reach(**kwargs) -> gymnasium.Env: ...

and users build them by name with :func:`make`. Plugins are discovered in the modules under
``teachbot.envs``, ``teachbot.agents``, ``teachbot.robots`` and ``teachbot.experiments``, so adding
a file is all a new plugin needs. Discovery is light: :func:`get` / :func:`make` first find the
module that registers a name by reading the package's source text (a regex over ``register("kind",
"name"``, no import) and import only that module; a name the scan misses imports the whole
package (as :func:`entries`, used for listing, always does). So ``make("env", "arena")`` never
loads MuJoCo or torch.

Every env is also registered with gymnasium as ``teachbot/<CamelName>-v0``, without importing
gymnasium at ``import teachbot`` (it costs ~0.2 CPU-s): :func:`register_gym_envs` runs at once if
gymnasium is already imported, else from a post-import hook when it is (see :func:`install_gym_hook`).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import pkgutil
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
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
    if "gymnasium" not in sys.modules:
        return  # the post-import hook registers every env when gymnasium is imported
    import gymnasium

    if gid not in gymnasium.registry:
        gymnasium.register(id=gid, entry_point="teachbot.registry:_gym_entry_point", kwargs={"_name": name})


def register_gym_envs() -> None:
    """Register every teachbot env (found by the source scan, nothing imported) with gymnasium."""
    for name in names("env"):
        _register_with_gymnasium(gym_id_for(name), name)


class _GymPostImportHook(importlib.abc.MetaPathFinder):
    """Runs :func:`register_gym_envs` right after ``gymnasium`` is imported (PEP 369's idea)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)  # find the real module with the other finders
        spec = importlib.util.find_spec("gymnasium")
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        exec_module = loader.exec_module

        def exec_and_register(module: Any) -> None:
            exec_module(module)
            register_gym_envs()

        loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


def install_gym_hook() -> None:
    """Make ``gymnasium.make("teachbot/...")`` work whether gymnasium is imported before or after."""
    if "gymnasium" in sys.modules:
        register_gym_envs()
    elif not any(isinstance(f, _GymPostImportHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymPostImportHook())


def _gym_entry_point(_name: str, **kwargs: Any) -> Any:
    return make("env", _name, **kwargs)


_REGISTER_RE = re.compile(r"""register\(\s*["'](env|agent|robot|experiment)["']\s*,\s*["']([\w.\-]+)["']""")
_SCANNED: dict[Kind, dict[str, str]] = {}


def scan(kind: Kind) -> dict[str, str]:
    """{name: module} of every ``register("kind", "name"`` in the kind's package source (no import)."""
    if kind in _SCANNED:
        return _SCANNED[kind]
    spec = importlib.util.find_spec(_PACKAGES[kind])
    found: dict[str, str] = {}
    for root in spec.submodule_search_locations or [] if spec else []:
        base = Path(root)
        for f in sorted(base.rglob("*.py")):
            rel = f.relative_to(base).with_suffix("")
            if any(part.startswith("_") for part in rel.parts) or rel.name == "base":
                continue
            try:
                text = f.read_text(encoding="utf-8")
            except OSError:
                continue
            module = ".".join([_PACKAGES[kind], *rel.parts])
            for k, name in _REGISTER_RE.findall(text):
                if k == kind:
                    found.setdefault(name, module)
    _SCANNED[kind] = found
    return found


def names(kind: Kind) -> list[str]:
    """Every known name of ``kind`` (registered, or found by the source scan), nothing imported."""
    return sorted({*_REGISTRY[kind], *scan(kind)})


def has(kind: Kind, name: str) -> bool:
    """Whether ``name`` is a registered ``kind`` or one the source scan finds (imports at most the
    module that registers it; never the whole package)."""
    if name not in _REGISTRY[kind] and name in scan(kind):
        importlib.import_module(scan(kind)[name])
    return name in _REGISTRY[kind]


_SKIPPED: dict[str, str] = {}  # module -> the missing optional package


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
        try:
            importlib.import_module(info.name)
        except ModuleNotFoundError as exc:  # a module needing an extra that is not installed
            from teachbot.extras import install_hint

            if exc.name is None or install_hint(exc.name) is None:
                raise
            _SKIPPED[info.name] = exc.name  # its entries stay unlisted; using one names the extra


def entries(kind: Kind) -> dict[str, Entry]:
    load(kind)
    return dict(sorted(_REGISTRY[kind].items()))


def get(kind: Kind, name: str) -> Entry:
    """The entry ``name``: imports only the module that registers it (the whole package if the
    source scan does not know the name)."""
    if name not in _REGISTRY[kind]:
        module = scan(kind).get(name)
        if module is not None:
            importlib.import_module(module)
        if name not in _REGISTRY[kind]:
            load(kind)
    if name not in _REGISTRY[kind]:
        known = names(kind)
        raise UnknownNameError(f"unknown {kind} {name!r}; known {kind}s: {', '.join(known) or '(none)'}")
    return _REGISTRY[kind][name]


def make(kind: Kind, name: str, **kwargs: Any) -> Any:
    """Build the registered ``kind`` called ``name`` with ``kwargs``."""
    return get(kind, name).factory(**kwargs)


def _looks_like_gym_id(name: str) -> bool:
    return "-v" in name or "/" in name or ":" in name


def make_env(name: str, **kwargs: Any) -> Any:
    """A teachbot env by name, or any installed gymnasium id (``FetchReach-v4``, ``Pendulum-v1``)."""
    if has("env", name) or (not _looks_like_gym_id(name) and name in entries("env")):
        try:
            return make("env", name, **kwargs)
        except ValueError as e:  # an env refusing a setting names it (start='nowhere': ...)
            if not kwargs or type(e) is not ValueError:
                raise
            from teachbot.errors import SettingError

            raise SettingError(f"env {name!r}: {e}") from None
    import gymnasium

    if name.startswith("Fetch") or name.startswith("Hand"):
        import gymnasium_robotics

        gymnasium.register_envs(gymnasium_robotics)
    try:
        return gymnasium.make(name, **kwargs)
    except gymnasium.error.Error as exc:
        known = ", ".join(names("env"))
        raise UnknownNameError(
            f"unknown env {name!r}: not a teachbot env ({known}) and gymnasium says: {exc}"
        ) from exc
