"""The house's shape: the layers contracts of pyproject.toml hold (import-linter), no import circle, no Python file
over 600 lines and no function over 100 lines in src/marths (docs/architecture.md).

The imports are read from the source with ``ast`` — every import counts, those inside functions and under
``TYPE_CHECKING`` too — so a lazy import that goes up a layer is caught like a top-level one.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PKG = SRC / "marths"


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _graph() -> dict[str, set[str]]:
    files = sorted(PKG.rglob("*.py"))
    mods = {_module(f): f for f in files}
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        base = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                frm = node.module or ""
                if node.level:
                    b = base
                    for _ in range(node.level - 1):
                        b = b.rpartition(".")[0]
                    frm = f"{b}.{node.module}" if node.module else b
                targets = [f"{frm}.{a.name}" if f"{frm}.{a.name}" in mods else frm for a in node.names]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m and t.startswith("marths"):
                    edges[m].add(t)
    return edges


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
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


def test_circle_finder_finds_a_circle():
    """The check itself can fail: a made-up graph with one circle of three and a tail."""
    g = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}
    assert _circles(g) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle():
    circles = _circles(_graph())
    assert circles == [], f"import circles: {circles}"


def test_no_long_file_or_function():
    long_files, long_functions = [], []
    for f in sorted(PKG.rglob("*.py")):
        text = f.read_text()
        n = len(text.splitlines())
        if n > 600:
            long_files.append(f"{f.relative_to(SRC)} ({n} lines)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                span = node.end_lineno - node.lineno + 1
                if span > 100:
                    long_functions.append(f"{f.relative_to(SRC)}:{node.name} ({span} lines)")
    assert long_files == [], f"files over 600 lines: {long_files}"
    assert long_functions == [], f"functions over 100 lines: {long_functions}"


def test_import_linter_contracts_hold():
    """`lint-imports` (import-linter, the test extra) with the contracts of pyproject.toml: the layers from the
    command line down to the leaves, nothing imports the command line, the loop imports no design-time module."""
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    proc = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout, proc.stdout[-2000:]


def test_every_package_is_in_a_layer():
    """The layers contract names every package and top-level module of src/marths (a new one must be placed)."""
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    contract = next(c for c in cfg["tool"]["importlinter"]["contracts"] if c["type"] == "layers")
    named = {m.strip() for layer in contract["layers"] for part in layer.split("|") for m in part.split(":")}
    top = {f"marths.{p.stem if p.is_file() else p.name}" for p in PKG.iterdir()
           if (p.suffix == ".py" and p.stem not in ("__init__", "__main__")) or (p / "__init__.py").exists()}
    assert top - named == set(), f"not in any layer: {sorted(top - named)}"
