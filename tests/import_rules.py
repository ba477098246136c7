"""The import rules of docs/architecture (BRIEF layout), read off the source with ast:
imports at the top of a module (a function may defer only an optional heavy
dependency, saying so), no private name imported from another module, the one-way
direction between the top-level packages, and no import cycle."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ("fusion", "planner", "demo", "robot_assets")
# Imported inside a function on purpose (heavy, or optional), with a comment saying so.
DEFERRABLE = ("matplotlib", "dask", "distributed")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(folder: str) -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / folder).rglob("*.py"))}


def _imports(node: ast.AST, name: str, is_package: bool):
    """(imported module, imported names, line) of every import statement under ``node``."""
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            for a in n.names:
                yield a.name, (), n.lineno
        elif isinstance(n, ast.ImportFrom):
            if n.level:  # relative: resolve against this module's package
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (n.level - 1)]
                mod = ".".join(base + ([n.module] if n.module else []))
            else:
                mod = n.module
            yield mod, tuple(a.name for a in n.names), n.lineno


def function_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, module, says why) of every import inside a function of ``path``."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    out = []
    for fn in ast.walk(ast.parse(text)):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for mod, _, line in _imports(fn, module_name(path), path.name == "__init__.py"):
                why = any("deferred on purpose" in lines[i] for i in range(fn.lineno - 1, line - 1))
                out.append((line, mod, why))
    return out


def top_level_imports(path: Path) -> list[tuple[str, tuple[str, ...], int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    name, pkg = module_name(path), path.name == "__init__.py"
    return [imp for stmt in tree.body for imp in _imports(stmt, name, pkg)]


def all_imports(path: Path):
    return list(_imports(ast.parse(path.read_text(encoding="utf-8")), module_name(path), path.name == "__init__.py"))


def misplaced_imports(folder: str) -> list[str]:
    """Imports inside functions that are not a deferred optional heavy dependency
    with a comment saying so."""
    bad = []
    for name, path in modules(folder).items():
        for line, mod, why in function_imports(path):
            if mod.split(".")[0] not in DEFERRABLE or not why:
                bad.append(f"{path.relative_to(ROOT)}:{line}: import {mod} inside a function")
    return bad


def private_imports(folder: str) -> list[str]:
    """``from project_module import _name`` anywhere in ``folder``."""
    bad = []
    for name, path in modules(folder).items():
        for mod, names, line in all_imports(path):
            if mod.split(".")[0] in PROJECT:
                bad += [f"{path.relative_to(ROOT)}:{line}: {n} from {mod}" for n in names
                        if n.startswith("_") and not n.startswith("__")]
    return bad


def imports_of_packages(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    return [f"{path.relative_to(ROOT)}:{line}: imports {mod}"
            for name, path in modules(folder).items() for mod, _, line in all_imports(path)
            if mod.split(".")[0] in forbidden]


def cycles(folder: str) -> list[list[str]]:
    """Import cycles among the modules of ``folder`` through module-level imports
    (importing a.b.c imports the packages a and a.b first)."""
    mods = modules(folder)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        deps = set()
        for mod, names, _ in top_level_imports(path):
            targets = [mod] + [f"{mod}.{n}" for n in names]
            for t in targets:
                parts = t.split(".")
                deps |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)} & set(mods)
        deps.discard(name)
        # a package's own __init__ is imported before its modules: not an edge back
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    found, state = [], {}

    def visit(n, stack):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                found.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [])
    return found
