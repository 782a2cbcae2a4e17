"""The package's import layers (docs/design/layers.md), checked on the source: every import of
every module, late ones (inside functions) and ``TYPE_CHECKING`` ones included, goes to its own
layer or one below; no module imports itself through others (no circle); no module reaches
into another's private names; the MAVLink bridge imports nothing of the autopilot.

An own checker rather than import-linter: it is ~100 lines, needs no configuration language,
and sees late imports (import-linter's graph does too, but its layers contract allows
``TYPE_CHECKING`` imports to be excluded only wholesale)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

#: The layers of ``autopilot``, bottom first: a module may import its own layer's modules and
#: any below, never one above.  Several packages in one layer may import each other (no
#: circle).  ``autopilot/__init__.py`` (the version) sits below everything.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("model",),
    ("tick",),
    ("world",),
    ("guidance", "controllers"),
    ("mission",),
    ("flight",),
    ("output",),
    ("app",),
    ("aot",),
)


@dataclass(frozen=True)
class Import:
    """One import: from ``module`` (dotted) of ``target`` (dotted; a module or a package),
    at ``line``; ``names`` the names taken from it (``from target import a, b``)."""

    module: str
    target: str
    line: int
    names: tuple[str, ...]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of ``autopilot`` and ``mavlink_bridge``: name → file."""
    out = {}
    for pkg in ("autopilot", "mavlink_bridge"):
        for p in sorted((REPO / pkg).rglob("*.py")):
            out[module_name(p)] = p
    return out


def imports_of(name: str, path: Path, known: dict[str, Path]) -> Iterator[Import]:
    """Every import statement in the module's file, anywhere in it, resolved to modules
    (``from pkg import sub`` is an import of ``pkg.sub`` when that is a module)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield Import(name, a.name, node.lineno, ())
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [a.name for a in node.names if f"{target}.{a.name}" in known]
            others = tuple(a.name for a in node.names if f"{target}.{a.name}" not in known)
            for s in subs:
                yield Import(name, f"{target}.{s}", node.lineno, ())
            if others or not subs:
                yield Import(name, target, node.lineno, others)


def layer(name: str) -> int | None:
    """The layer index of an ``autopilot`` module (−1: the package itself), else None."""
    parts = name.split(".")
    if parts[0] != "autopilot":
        return None
    if len(parts) == 1:
        return -1
    for i, pkgs in enumerate(LAYERS):
        if parts[1] in pkgs:
            return i
    raise AssertionError(f"{name} is in no layer: add its package to LAYERS and the docs")


def all_imports() -> list[Import]:
    known = modules()
    return [imp for name, path in known.items() for imp in imports_of(name, path, known)
            if imp.target.split(".")[0] in ("autopilot", "mavlink_bridge")]


def test_every_package_is_in_a_layer() -> None:
    for name in modules():
        layer(name)


def test_no_import_goes_up_a_layer() -> None:
    bad = []
    for imp in all_imports():
        lo, lt = layer(imp.module), layer(imp.target)
        if lo is not None and lt is not None and lt > lo:
            bad.append(f"{imp.module}:{imp.line} imports {imp.target} "
                       f"({'/'.join(LAYERS[lo])} → {'/'.join(LAYERS[lt])}, a layer up)")
    assert not bad, "\n".join(bad)


def test_the_bridge_imports_nothing_of_the_autopilot() -> None:
    bad = [f"{i.module}:{i.line} imports {i.target}" for i in all_imports()
           if i.module.startswith("mavlink_bridge") and i.target.startswith("autopilot")]
    assert not bad, "\n".join(bad)


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), or of one that
    imports itself."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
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
            if len(comp) > 1 or v in edges.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def module_edges() -> dict[str, set[str]]:
    """Module → the modules it imports (a package's ``__init__`` counts as the package;
    a package importing its own submodules is its job, not a circle, so those edges and the
    submodules' imports of their own package's ``__init__`` are kept: they would be one)."""
    edges: dict[str, set[str]] = {}
    for imp in all_imports():
        if imp.target != imp.module:
            edges.setdefault(imp.module, set()).add(imp.target)
    return edges


def test_the_checker_finds_a_circle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle() -> None:
    found = cycles(module_edges())
    assert not found, "import circles:\n" + "\n".join(" ↔ ".join(c) for c in found)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_no_module_takes_another_modules_private_names() -> None:
    """``from x import _y``, ``x._y`` on an imported flywing module, and imports of a private
    module (``x._y``) from outside its package."""
    known = modules()
    bad = []
    for name, path in known.items():
        aliases: dict[str, str] = {}
        tree = ast.parse(path.read_text(), str(path))
        for imp in imports_of(name, path, known):
            if not imp.target.startswith(("autopilot", "mavlink_bridge")):
                continue
            bad += [f"{name}:{imp.line} takes {imp.target}.{n}" for n in imp.names
                    if _private(n)]
            leaf = imp.target.rsplit(".", 1)
            if len(leaf) == 2 and _private(leaf[1]):
                owner = leaf[0]
                own_pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
                if own_pkg != owner:
                    bad.append(f"{name}:{imp.line} imports the private module {imp.target}")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for a in node.names:
                    if f"{node.module}.{a.name}" in known:
                        aliases[a.asname or a.name] = f"{node.module}.{a.name}"
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname and a.name in known:
                        aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr)
                    and aliases[node.value.id] != name):
                bad.append(f"{name}:{node.lineno} reads {aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(sorted(set(bad)))


@pytest.mark.parametrize("source, expect", [
    ("from autopilot.app import cli\n", "a layer up"),
    ("def late():\n    from autopilot.flight.loop import Flight\n", "a layer up"),
])
def test_the_checker_sees_an_upward_import(tmp_path: Path, source: str, expect: str) -> None:
    """A late import from a tick module to the app is found (the checker is not blind)."""
    known = {"autopilot.tick.fake": tmp_path / "fake.py", "autopilot.app.cli": tmp_path,
             "autopilot.flight.loop": tmp_path}
    (tmp_path / "fake.py").write_text(source)
    found = list(imports_of("autopilot.tick.fake", tmp_path / "fake.py", known))
    assert found
    lo = layer("autopilot.tick.fake")
    assert lo is not None
    assert all((layer(i.target) or -1) > lo for i in found), expect
