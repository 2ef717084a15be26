"""Every import in ``src/sraf`` keeps to the layer table of docs/architecture.md (issue 20).

A module imports only from its own layer or a lower one — imports inside functions included —
except the imports the document lists as still to be moved (each of which must still exist, so
the list cannot go stale); and no modules of different layers import each other in a circle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "sraf"
DOC = ROOT / "docs" / "architecture.md"


def _table(tag: str) -> list[list[str]]:
    text = DOC.read_text()
    body = text.split(f"<!-- {tag} -->")[1].split(f"<!-- /{tag} -->")[0]
    rows = [line for line in body.strip().splitlines()[2:] if line.startswith("|")]
    return [[c.strip() for c in row.strip("|").split("|")] for row in rows]


def _layers() -> dict[str, int]:
    out = {}
    for n, (name, modules) in enumerate(_table("layers")):
        assert name.split()[0] == str(n), f"layer row {n} is numbered {name!r}"
        for m in re.findall(r"`([\w.]+)`", modules):
            out[m] = n
    return out


def _layer_of(module: str, layers: dict[str, int]) -> int:
    parts = module.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in layers:
            return layers[".".join(parts[:k])]
    raise AssertionError(f"{module} is in no layer of docs/architecture.md")


def _module_name(path: Path) -> tuple[str, str]:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
        return ".".join(parts), ".".join(parts)
    return ".".join(parts), ".".join(parts[:-1])


def _imports() -> list[tuple[str, str]]:
    """``(importing module, imported module)`` for every sraf import, at any depth of the code."""
    out = []
    for path in sorted(SRC.rglob("*.py")):
        mod, pkg = _module_name(path)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if not target.startswith("sraf"):
                    continue
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    # ``from . import x``: x is a module of the package, or a name defined in it
                    out.append((mod, full if _is_module(full) or full in _layers() else target))
            elif isinstance(node, ast.Import):
                out += [(mod, a.name) for a in node.names if a.name.startswith("sraf")]
    return out


def _is_module(name: str) -> bool:
    p = SRC.parent.joinpath(*name.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def test_every_module_has_a_layer():
    layers = _layers()
    for path in SRC.rglob("*.py"):
        _layer_of(_module_name(path)[0], layers)


def test_no_import_goes_up_a_layer():
    layers = _layers()
    debts = {(a.strip("`"), b.strip("`")) for a, b, _ in _table("debts")}
    up = set()
    for a, b in _imports():
        if _layer_of(b, layers) > _layer_of(a, layers):
            up.add((a, b))
    assert not up - debts, f"imports up the layer table: {sorted(up - debts)}"
    assert not debts - up, f"listed as still to move but gone (remove from docs/architecture.md): {sorted(debts - up)}"


def test_no_circle_across_layers():
    layers = _layers()
    edges: dict[str, set[str]] = {}
    for a, b in _imports():
        if _layer_of(a, layers) != _layer_of(b, layers):
            edges.setdefault(a, set()).add(b)
    state: dict[str, int] = {}

    def visit(n, trail):
        state[n] = 1
        for m in edges.get(n, ()):
            if state.get(m) == 1:
                raise AssertionError("import circle: " + " -> ".join(trail + [n, m]))
            if not state.get(m):
                visit(m, trail + [n])
        state[n] = 2

    for n in list(edges):
        if not state.get(n):
            visit(n, [])


def test_the_search_never_imports_plotting():
    """Not even lazily: results are drawn through sraf.notebook's registry (filled by sraf.plot)."""
    bad = [(a, b) for a, b in _imports() if a.startswith("sraf.search") and b.startswith(("sraf.plot", "sraf.cli"))]
    assert not bad


def test_the_model_and_the_evaluators_import_no_layer_above_their_own():
    """The model's stack limits read the ground floor's memory probe, not the budget; the IR-SIM replay
    asks sraf.notebook's registry how it is drawn (filled by sraf.plot), never plotting itself."""
    bad = [(a, b) for a, b in _imports()
           if (a.startswith("sraf.model") and b.startswith("sraf.budget"))
           or (a.startswith("sraf.evaluate") and b.startswith(("sraf.plot", "sraf.search")))]
    assert not bad
