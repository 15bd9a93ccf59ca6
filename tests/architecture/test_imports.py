"""Architecture rules, checked on the source: one ordered list of layers that every package and
top-level module belongs to, imports that only point down (imports inside functions counted), no
import cycles at all (lazy ones too), no import of another module's private name, and
``import teachbot`` / ``teachbot --help`` stay light."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
HEAVY = ("mujoco", "torch", "httpx", "OpenGL")

#: The layers, lowest first. A module may import modules of its own layer or of a lower one, never
#: of a higher one. A module belongs to the layer of the longest prefix below that names it
#: (``teachbot.envs.arm.image`` is an image env, every other ``teachbot.envs.*`` a task env).
#: ``rollout`` (the one episode loop, over any env and policy; it imports no other teachbot module)
#: is in the core: agents (PETS' step response, HITL annotation), ``video`` and ``interrupt`` use it.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "core",
        (
            "teachbot",
            *(
                f"teachbot.{m}"
                for m in "errors config config_docs registry io rundir safety buffers stats plots interrupt "
                "extras devices deploy_stats video report datasets lerobot_format embedded rollout".split()
            ),
        ),
    ),
    ("robots", ("teachbot.robots",)),
    ("task envs", ("teachbot.envs",)),
    ("perception", ("teachbot.perception",)),
    ("image envs", ("teachbot.envs.arm.image",)),
    ("agents", ("teachbot.agents",)),
    ("training", ("teachbot.train", "teachbot.train_vec", "teachbot.evaluate")),
    ("pipelines", ("teachbot.pipelines",)),
    ("experiments", ("teachbot.experiments",)),
    ("sweep", ("teachbot.sweep",)),
    ("panel", ("teachbot.panel",)),  # the browser control panel (served by commands.panel)
    ("commands", ("teachbot.commands",)),
    ("cli", ("teachbot.cli",)),
]


def _module_name(src: Path, path: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def find_modules(src: Path) -> dict[str, Path]:
    return {_module_name(src, p): p for p in sorted((src / "teachbot").rglob("*.py"))}


MODULES = find_modules(SRC)


def layer_of(mod: str) -> int | None:
    """Index in LAYERS of ``mod``'s layer (longest matching prefix), None if no layer names it."""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for pre in prefixes:
            hit = mod == pre or (pre != "teachbot" and mod.startswith(pre + "."))
            if hit and len(pre) > best_len:
                best, best_len = i, len(pre)
    return best


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _import_nodes(tree: ast.Module, top_level_only: bool) -> list[ast.AST]:
    """Import statements (and ``importlib.import_module("teachbot...")`` calls) of a module: at
    module level only (in ``if``/``try``/``with`` blocks and class bodies too), or anywhere,
    functions included. ``if TYPE_CHECKING:`` blocks are never executed: skipped."""
    out: list[ast.AST] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for sub in node.orelse:
                visit(sub)
            return
        if top_level_only and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.append(node)
        elif isinstance(node, ast.Call) and not top_level_only:
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name == "import_module" and node.args and isinstance(node.args[0], ast.Constant):
                out.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def imports(mod: str, top_level_only: bool, modules: dict[str, Path] = MODULES) -> dict[str, int]:
    """teachbot modules that ``mod`` imports -> the line of the (first) import."""
    path = modules[mod]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: dict[str, int] = {}
    for node in _import_nodes(tree, top_level_only):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(mod, path.name == "__init__.py", node)
            names = [target, *(f"{target}.{a.name}" for a in node.names)]  # `from pkg import submodule`
        elif isinstance(node, ast.Call):
            names = [str(node.args[0].value)]  # type: ignore[attr-defined]
        for n in names:
            if n in modules and n != mod:
                out.setdefault(n, node.lineno)  # type: ignore[attr-defined]
    return out


def graph(top_level_only: bool, modules: dict[str, Path] = MODULES) -> dict[str, dict[str, int]]:
    return {m: imports(m, top_level_only, modules) for m in modules}


def unlayered(modules: dict[str, Path] = MODULES) -> list[str]:
    return sorted(m for m in modules if layer_of(m) is None)


def upward_imports(g: dict[str, dict[str, int]]) -> list[str]:
    """Every import of a higher layer's module, as ``a (layer) -> b (layer), line N``."""
    bad = []
    for m, targets in g.items():
        lm = layer_of(m)
        for t, line in targets.items():
            lt = layer_of(t)
            if lm is not None and lt is not None and lt > lm:
                bad.append(f"{m} ({LAYERS[lm][0]}) -> {t} ({LAYERS[lt][0]}), line {line}")
    return sorted(bad)


def private_imports(modules: dict[str, Path] = MODULES) -> list[str]:
    """``from teachbot.x import _name`` where ``_name`` is not a module: another module's private name
    (dunders such as ``__version__`` are public)."""
    bad = []
    for mod, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in _import_nodes(tree, top_level_only=False):
            if not isinstance(node, ast.ImportFrom):
                continue
            target = _resolve(mod, path.name == "__init__.py", node)
            if not (target == "teachbot" or target.startswith("teachbot.")):
                continue
            for a in node.names:
                private = a.name.startswith("_") and not (a.name.startswith("__") and a.name.endswith("__"))
                if private and f"{target}.{a.name}" not in modules:
                    bad.append(f"{mod} imports {target}.{a.name} (line {node.lineno})")
    return sorted(bad)


def cycles(g: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    sys.setrecursionlimit(10_000)

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            strong(v)
    return out


def _edges_within(g: dict[str, dict[str, int]], comp: list[str]) -> list[str]:
    return [f"{a} -> {b} (line {line})" for a in comp for b, line in g[a].items() if b in comp]


def test_the_import_scanner_sees_module_level_and_lazy_imports() -> None:
    # known facts of the tree: train imports rollout at module level, and the report only lazily
    assert "teachbot.rollout" in imports("teachbot.train", top_level_only=True)
    assert "teachbot.report" not in imports("teachbot.train", top_level_only=True)
    assert "teachbot.report" in imports("teachbot.train", top_level_only=False)
    # the parser finds the command modules by name (importlib.import_module with an f-string: not
    # counted); the CLI imports the package
    assert "teachbot.commands" in imports("teachbot.cli", top_level_only=False)


def test_every_package_and_module_is_in_one_layer() -> None:
    assert unlayered() == [], "modules no layer of LAYERS names (add them to the right layer)"
    stale = [p for _, prefixes in LAYERS for p in prefixes if p not in MODULES]
    assert stale == [], f"LAYERS names modules that do not exist: {stale}"


def test_imports_only_point_down_the_layers_even_inside_functions() -> None:
    assert upward_imports(graph(top_level_only=False)) == []


def test_nothing_imports_the_cli() -> None:
    g = graph(top_level_only=False)
    assert [m for m, targets in g.items() if "teachbot.cli" in targets] == []


def test_no_import_cycles_even_lazily() -> None:
    g = graph(top_level_only=False)
    found = cycles(g)
    assert found == [], "\n".join(line for comp in found for line in _edges_within(g, comp))


def test_no_module_imports_another_modules_private_name() -> None:
    assert private_imports() == []


def test_the_checks_catch_planted_violations(tmp_path: Path) -> None:
    """Each rule fails on a tree that breaks it (a lazy upward import, a lazy cycle, a private
    name, a module in no layer) and passes on the same tree without the breakage."""
    files = {
        "teachbot/__init__.py": "",
        "teachbot/config.py": "from teachbot.registry import get\n",
        "teachbot/registry.py": "def get():\n    from teachbot.config import _secret\n",  # cycle + private
        "teachbot/robots/__init__.py": "",
        "teachbot/robots/arm.py": "def f():\n    import teachbot.envs.reach\n",  # upward, lazily
        "teachbot/envs/__init__.py": "",
        "teachbot/envs/reach.py": "import teachbot.config\n",
        "teachbot/extra_thing.py": "",  # in no layer
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    mods = find_modules(tmp_path)
    g = graph(False, mods)
    assert upward_imports(g) == ["teachbot.robots.arm (robots) -> teachbot.envs.reach (task envs), line 2"]
    assert cycles(g) == [["teachbot.config", "teachbot.registry"]]
    assert cycles(graph(True, mods)) == []  # the cycle is a lazy one: only the full scan sees it
    assert private_imports(mods) == ["teachbot.registry imports teachbot.config._secret (line 2)"]
    assert unlayered(mods) == ["teachbot.extra_thing"]


def _loaded(code: str) -> list[str]:
    r = subprocess.run(
        [sys.executable, "-c", code + f"\nimport sys; print([m for m in {HEAVY!r} if m in sys.modules])"],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(SRC)},
    )
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])  # noqa: S307 - our own printed list


def test_import_teachbot_loads_no_simulator_torch_or_http() -> None:
    assert _loaded("import teachbot") == []
    assert (
        "MUJOCO_GL"
        not in subprocess.run(
            [sys.executable, "-c", "import os, teachbot; print(sorted(os.environ))"],
            capture_output=True,
            text=True,
            timeout=120,
            env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(SRC)},
        ).stdout
    )  # nothing sets MUJOCO_GL at import of a light module


def test_teachbot_help_loads_no_simulator_torch_or_http() -> None:
    code = (
        "from teachbot.commands import build_parser\n"
        "try:\n    build_parser().parse_args(['--help'])\nexcept SystemExit:\n    pass"
    )
    assert _loaded(code) == []


@pytest.mark.parametrize("order", ["teachbot first", "gymnasium first"])
def test_gymnasium_make_works_after_import_teachbot(order: str) -> None:
    first, second = ("teachbot", "gymnasium") if order == "teachbot first" else ("gymnasium", "teachbot")
    code = (
        f"import {first}, {second}\nimport gymnasium\n"
        "env = gymnasium.make('teachbot/PointReach-v0')\nobs, _ = env.reset(seed=0)\n"
        "assert obs['desired_goal'].shape == (2,)\n"
        "assert 'teachbot/ArmReach-v0' in gymnasium.registry and 'teachbot/Arena-v0' in gymnasium.registry"
    )
    assert _loaded(code) == []  # point-reach on the point robot: still no MuJoCo


def test_making_a_rover_env_loads_no_mujoco_or_torch() -> None:
    assert _loaded("import teachbot\nteachbot.make_env('arena').reset(seed=0)") == []


def test_the_source_scan_finds_exactly_what_importing_registers() -> None:
    """The light registry lookup (regex over the source) agrees with importing every module."""
    from teachbot import registry

    for kind in registry.KINDS:
        found, registered = set(registry.scan(kind)), registry.entries(kind)
        assert found <= set(registered), (kind, found - set(registered))
        # plugins registered from outside the package (tests' toy robot/agent) are not scanned
        inside = {n for n, e in registered.items() if e.factory.__module__.startswith("teachbot.")}
        assert inside <= found, (kind, inside - found)
