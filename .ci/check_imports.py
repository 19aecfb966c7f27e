#!/usr/bin/env python3
"""Import cycles and layer direction of a package, read from the modules' own ``import``
statements (ast; nothing is imported or run).

Every import counts, at module level or inside a function (a local import is still a
dependency; hiding a cycle in a function does not remove it), except those under
``if TYPE_CHECKING:``.  Two checks:

1. cycles: strongly connected components of the module graph with more than one module, and
   of the graph of the package's parts (``longitudinal/`` importing ``estimators/`` and back is
   a cycle even when no two modules import each other);
2. layers: the package's parts point one way, ``cli -> jobs -> pipeline -> steps ->
   estimators/models/dsp``, with ``io`` and ``config`` underneath (``LAYERS`` below: a module
   may import only from its own layer or a lower one).

Usage: ``python .ci/check_imports.py [PACKAGE_DIR]`` (default ``vehest_cli``).  Prints each
problem and exits 1 when there is any, else prints a one-line count and exits 0.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

# part of the package (first dotted component below it, or a top-level module) -> layer;
# higher layers may import lower ones, never the reverse.  Parts not listed are layer 0's
# neighbours only when their layer is given: an unlisted part is reported.
LAYERS = {
    "errors": 0, "units": 0, "flags": 0, "yamlsafe": 0, "smallfiles": 0, "_startup": 0, "dsp": 0, "models": 0, "predictors": 0,
    "channels": 1, "config": 1, "noconfig": 1, "vehicles": 1, "io": 1, "artifacts": 1, "sim": 1,
    "estimators": 2, "longitudinal": 2, "terrain": 2, "fusion": 2,
    "steps": 3,
    "pipeline": 4,
    "report": 5, "jobs": 5, "estimate": 5, "batch": 5, "api": 5,
    "cli": 6, "console": 6, "__init__": 0, "__main__": 6,
}


def module_name(pkg_dir: Path, path: Path) -> str:
    rel = path.relative_to(pkg_dir.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _in_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imports_of(path: Path, mod: str, is_pkg: bool, known: set[str]) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out: set[str] = set()
    package = mod if is_pkg else mod.rpartition(".")[0]

    def resolve(name: str) -> str | None:
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _in_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                for a in child.names:
                    r = resolve(a.name)
                    if r:
                        out.add(r)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                for a in child.names:  # `from . import x` / `from .pkg import submodule`
                    r = resolve(f"{target}.{a.name}")
                    if r and r != resolve(target):
                        out.add(r)
                        continue
                    r = resolve(target)
                    if r:
                        out.add(r)
            visit(child)

    visit(tree)
    out.discard(mod)
    return out


def graph(pkg_dir: Path) -> dict[str, set[str]]:
    files = {module_name(pkg_dir, p): p for p in sorted(pkg_dir.rglob("*.py"))}
    known = set(files)
    return {m: imports_of(p, m, p.name == "__init__.py", known) for m, p in files.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of size > 1 (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]
    for root in g:
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(g.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def part(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def layer_violations(g: dict[str, set[str]]) -> list[str]:
    bad = []
    for m, deps in sorted(g.items()):
        pm = part(m)
        if pm not in LAYERS:
            bad.append(f"{m}: part '{pm}' has no layer in LAYERS (.ci/check_imports.py)")
            continue
        for d in sorted(deps):
            pd = part(d)
            if pd in LAYERS and pd != pm and LAYERS[pd] > LAYERS[pm]:
                bad.append(f"{m} (layer {LAYERS[pm]}, {pm}) imports {d} (layer {LAYERS[pd]}, {pd}): upward")
    return bad


def main(argv: list[str]) -> int:
    pkg = Path(argv[1] if len(argv) > 1 else Path(__file__).resolve().parent.parent / "vehest_cli")
    g = graph(pkg)
    found = cycles(g)
    parts: dict[str, set[str]] = {}
    for m, deps in g.items():
        parts.setdefault(part(m), set()).update(part(d) for d in deps if part(d) != part(m))
    found += [[f"{p} (package)" for p in comp] for comp in cycles(parts)]
    for comp in found:
        print(f"import cycle ({len(comp)} modules): {' -> '.join(comp)}")
    upward = layer_violations(g) if pkg.name == "vehest_cli" else []
    for line in upward:
        print(f"layer: {line}")
    edges = sum(len(v) for v in g.values())
    if found or upward:
        print(f"{len(found)} import cycles, {len(upward)} upward imports in {len(g)} modules ({edges} imports)")
        return 1
    print(f"import check: 0 cycles, 0 upward imports in {len(g)} modules ({edges} imports)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
