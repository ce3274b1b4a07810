"""The rooms of ``docs/architecture.md`` (design.md section 2), checked on the source: every import
of every library module (top level and inside functions; ``if TYPE_CHECKING:`` blocks do not run
and are left out) is parsed with :mod:`ast`, without importing anything.

- A package imports only packages of lower layers and its own (``datasets`` may also import the
  sensors core); nothing of ours imports the ``dtof`` command line, ``bench``, ``tools`` or
  ``tests``.
- No package imports a third-party module its room forbids (bpy, torch, mitsuba, cv2 ...).
- No import cycle between our modules (strongly connected components of the module graph,
  lazy imports included: a circle through a function-level import is still a circle).

Known exceptions are listed below by name with the reason and the fix; an exception that is no
longer there fails the test too, so the lists only shrink.
"""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.core

ROOT = Path(__file__).resolve().parent.parent

LAYERS: dict[str, int] = {
    "frameio": 0,
    "scenes": 1,
    "viz": 1,
    "studio": 2,
    "sensors": 2,
    "datasets": 2,
    "farm": 3,
    "trainer": 3,
    "dtof": 4,
}
"""Package -> layer (docs/architecture.md). ``dtof`` (the command line) is on top."""

ALSO_ALLOWED = {("datasets", "sensors")}
"""(package, package) edges within one layer that the design allows: importers read the sensors
core for sparse inputs."""

OUTSIDE = ("bench", "tools", "tests")
"""May import anything; library code never imports them."""

FORBIDDEN: dict[str, set[str]] = {
    "frameio": {"bpy", "torch", "mitsuba", "drjit", "mitransient", "pyoidn"},
    "scenes": {"bpy", "torch", "mitsuba", "drjit", "mitransient", "cv2", "pyoidn"},
    "viz": {"bpy", "torch", "mitsuba", "drjit", "mitransient", "pyoidn"},
    "studio": {"torch", "cv2", "mitsuba", "drjit", "mitransient", "pyoidn"},
    "studio.mitsuba": {"torch", "mitransient"},
    "sensors": {"bpy", "torch", "mitsuba", "drjit", "mitransient", "pyoidn"},
    "sensors.mitsuba": {"bpy", "torch", "pyoidn"},
    "datasets": {"bpy", "torch", "mitsuba", "drjit", "mitransient", "pyoidn"},
    "trainer": {"bpy", "mitsuba", "drjit", "mitransient", "pyoidn"},
}
"""Third-party modules each room must not import (anywhere in it). A room is a package or a
subpackage with its own rules (``studio.mitsuba`` may use Mitsuba, OpenCV and Open Image Denoise;
the rest of the studio, which runs beside Blender's own OIDN libraries, may not; only
``sensors.mitsuba`` of the sensors may use Mitsuba); a module belongs to the longest room that
contains it."""


def room_of(module: str) -> str:
    """The longest key of :data:`FORBIDDEN` that is ``module`` or a package above it."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in FORBIDDEN:
            return ".".join(parts[:n])
    return parts[0]


FORBIDDEN_AT_IMPORT: dict[str, set[str]] = {"farm": {"bpy", "torch"}}
"""Third-party modules a room must not import at module level (workers import them)."""

KNOWN_LAYER_BREAKS: dict[tuple[str, str], str] = {}
"""(importing module, imported module) -> why it is still there and what fixes it."""

KNOWN_CYCLES: dict[frozenset[str], str] = {}
"""Strongly connected components (as sets of modules) that are known -> why and the fix."""


def library_modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package ``__init__``) for every module of every package."""
    mods = {}
    for pkg in LAYERS:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


def module_imports(
    name: str, source: str, is_pkg: bool, known: set[str] | dict
) -> list[tuple[str, int, bool]]:
    """``(imported module, line, at module level)`` for every import in ``source``. Relative imports
    are resolved against ``name``; ``from X import y`` is ``X.y`` when that is a module in
    ``known``, else ``X``."""
    found: list[tuple[str, int, bool]] = []
    package = name.split(".") if is_pkg else name.split(".")[:-1]

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for branch in child.orelse:
                    visit(ast.Module(body=[branch], type_ignores=[]), top)
                continue
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[: len(package) - (child.level - 1)]
                    module = ".".join(base + ([child.module] if child.module else []))
                else:
                    module = child.module or ""
                for a in child.names:
                    sub = f"{module}.{a.name}"
                    found.append((sub if sub in known else module, child.lineno, top))
            inner = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            visit(child, top and not inner)

    visit(ast.parse(source), True)
    return found


@functools.cache
def _scan():
    mods = library_modules()
    imports = {
        m: module_imports(m, p.read_text(encoding="utf-8"), is_pkg, mods) for m, (p, is_pkg) in mods.items()
    }
    return mods, imports


def _owner(module: str, mods) -> str | None:
    """The module of ours that ``module`` names (its longest known prefix), or None."""
    while module and module not in mods:
        module = module.rpartition(".")[0]
    return module or None


def strongly_connected(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Tarjan's strongly connected components with more than one member (or a self loop)."""
    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[frozenset[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return out


def test_the_scan_sees_every_package_and_every_kind_of_import():
    """The checker itself: all packages found, and top-level, lazy, relative and TYPE_CHECKING
    imports classified as they run."""
    mods, imports = _scan()
    assert {m.split(".")[0] for m in mods} == set(LAYERS) and len(mods) > 100
    assert sum(len(v) for v in imports.values()) > 500
    src = (
        "import os\nfrom typing import TYPE_CHECKING\nfrom . import b\nfrom .. import c\n"
        "from .b import x\nif TYPE_CHECKING:\n    import torch\nelse:\n    import json\n"
        "def f():\n    import bpy\n    from frameio.errors import ConfigError\n"
    )
    known = {"p.q.b", "p.c"}
    got = module_imports("p.q.a", src, False, known)
    assert got == [
        ("os", 1, True),
        ("typing", 2, True),
        ("p.q.b", 3, True),
        ("p.c", 4, True),
        ("p.q.b", 5, True),
        ("json", 9, True),
        ("bpy", 11, False),
        ("frameio.errors", 12, False),
    ]
    assert [room_of(m) for m in ("studio.mitsuba.export", "studio.batch", "sensors.spad", "farm.ray")] == [
        "studio.mitsuba",
        "studio",
        "sensors",
        "farm",
    ]
    assert strongly_connected({"a": {"b"}, "b": {"c", "a"}, "c": set(), "d": {"d"}}) == [
        frozenset({"a", "b"}),
        frozenset({"d"}),
    ]


def test_no_package_imports_above_its_layer_or_the_command_line():
    mods, imports = _scan()
    breaks: dict[tuple[str, str], str] = {}
    for module, found in imports.items():
        pkg = module.split(".")[0]
        for target, line, top in found:
            tpkg = target.split(".")[0]
            where = f"{mods[module][0].relative_to(ROOT)}:{line}{'' if top else ' (lazy)'}"
            if tpkg in OUTSIDE:
                breaks[(module, target)] = f"{where}: library code imports {tpkg}/"
            elif tpkg in LAYERS and tpkg != pkg and (pkg, tpkg) not in ALSO_ALLOWED:
                if LAYERS[tpkg] >= LAYERS[pkg]:
                    key = (module, _owner(target, mods) or target)
                    breaks[key] = (
                        f"{where}: {pkg} (layer {LAYERS[pkg]}) imports {target} (layer {LAYERS[tpkg]})"
                    )
    new = {k: v for k, v in breaks.items() if k not in KNOWN_LAYER_BREAKS}
    assert not new, "imports against the layers (docs/architecture.md):\n" + "\n".join(new.values())
    gone = sorted(set(KNOWN_LAYER_BREAKS) - set(breaks))
    assert not gone, f"fixed, remove from KNOWN_LAYER_BREAKS: {gone}"


def test_no_package_imports_a_forbidden_backend():
    mods, imports = _scan()
    bad = []
    for module, found in imports.items():
        pkg, room = module.split(".")[0], room_of(module)
        for target, line, top in found:
            top_name = target.split(".")[0]
            if top_name in FORBIDDEN.get(room, ()) or (top and top_name in FORBIDDEN_AT_IMPORT.get(pkg, ())):
                bad.append(f"{mods[module][0].relative_to(ROOT)}:{line}: {room} must not import {top_name}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles_between_our_modules():
    mods, imports = _scan()
    graph: dict[str, set[str]] = {}
    for module, found in imports.items():
        for target, _, _ in found:
            owner = _owner(target, mods)
            if owner and owner != module:
                graph.setdefault(module, set()).add(owner)
    cycles = strongly_connected(graph)
    new = [sorted(c) for c in cycles if c not in KNOWN_CYCLES]
    assert not new, f"import cycles (modules that import each other, also lazily): {new}"
    gone = [sorted(c) for c in KNOWN_CYCLES if c not in cycles]
    assert not gone, f"fixed, remove from KNOWN_CYCLES: {gone}"
