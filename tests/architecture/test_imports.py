"""Architecture rules, checked on the source: the robot layer never imports the task layer, no
import cycles, and ``import teachbot`` / ``teachbot --help`` stay light (issue 15)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
PKG = SRC / "teachbot"
HEAVY = ("mujoco", "torch", "httpx", "OpenGL")


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _resolve(mod: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".")
    is_pkg = MODULES[mod].name == "__init__.py"
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(mod: str, top_level_only: bool) -> set[str]:
    """teachbot modules that ``mod`` imports (module level only, or anywhere incl. functions)."""
    tree = ast.parse(MODULES[mod].read_text(encoding="utf-8"))
    out: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(mod, node)
                out.add(target)
                out.update(f"{target}.{a.name}" for a in node.names)  # `from pkg import submodule`
            elif isinstance(node, ast.If) and _is_type_checking(node):
                continue  # annotations only: never executed
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) and top_level_only:
                continue
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(node.body)
            elif isinstance(node, ast.ClassDef):
                visit(node.body)
            elif isinstance(node, (ast.If, ast.Try, ast.With, ast.For, ast.While)):
                for field in ("body", "orelse", "finalbody", "handlers"):
                    for sub in getattr(node, field, []) or []:
                        visit(sub.body if isinstance(sub, ast.ExceptHandler) else [sub])

    visit(tree.body)
    return {m for m in out if m in MODULES and m != mod}


def test_the_import_scanner_sees_module_level_and_lazy_imports() -> None:
    # known facts of the tree: train imports rollout at module level, and the report only lazily
    assert "teachbot.rollout" in imports("teachbot.train", top_level_only=True)
    assert "teachbot.report" not in imports("teachbot.train", top_level_only=True)
    assert "teachbot.report" in imports("teachbot.train", top_level_only=False)


def test_no_module_in_robots_imports_envs() -> None:
    bad = {
        m: sorted(t for t in imports(m, top_level_only=False) if t.startswith("teachbot.envs"))
        for m in MODULES
        if m.startswith("teachbot.robots")
    }
    bad = {m: t for m, t in bad.items() if t}
    assert bad == {}, f"the robot layer imports the task layer: {bad}"


def _cycles(top_level_only: bool) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    graph = {m: imports(m, top_level_only) for m in MODULES}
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
        for w in graph[v]:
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

    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_no_import_cycles_at_module_level() -> None:
    assert _cycles(top_level_only=True) == []


def test_no_import_cycles_between_the_layers_even_lazily() -> None:
    """Counting imports inside functions too, no two of robots / envs / agents / experiments /
    commands import each other both ways (e.g. the old agents/hitl/report <-> experiments/hitl)."""
    layer = lambda m: ".".join(m.split(".")[:2])  # noqa: E731 - teachbot.<layer>
    pairs = set()
    for m in MODULES:
        for t in imports(m, top_level_only=False):
            if layer(m) != layer(t):
                pairs.add((layer(m), layer(t)))
    both = sorted({tuple(sorted(p)) for p in pairs if (p[1], p[0]) in pairs})
    layers = {f"teachbot.{x}" for x in ("robots", "envs", "agents", "experiments", "commands")}
    assert [p for p in both if set(p) <= layers] == []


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
        "from teachbot.cli import build_parser\n"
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
