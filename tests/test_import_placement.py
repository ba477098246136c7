"""Where imports stand and what they may name (docs/architecture.md), read with ast
beside tests/test_architecture.py (which checks the graph itself): in fusion/,
demo/participants/ and demo/loop/ every import is at the top of its module, except
an optional heavy dependency (matplotlib, dask) that a function defers on purpose
with a comment saying so; and no module imports another module's private name."""
from __future__ import annotations

import ast
from pathlib import Path

from tests.test_architecture import PACKAGES, ROOT, collect_modules

CHECKED = ("fusion", "planner", "demo", "robot_assets")
DEFERRABLE = {"matplotlib", "dask", "distributed", "numba", "PIL", "pyxdf"}
REASON = "deferred on purpose"


def _source_module(node: ast.ImportFrom, name: str, is_pkg: bool) -> str:
    if not node.level:
        return node.module or ""
    base = (name if is_pkg else name.rpartition(".")[0]).split(".")
    base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
    return ".".join(base + ([node.module] if node.module else []))


def placement_problems(root: Path, checked=CHECKED) -> list[str]:
    """Imports inside functions that are not a commented deferral of DEFERRABLE,
    and private names imported from another project module."""
    bad = []
    for name, path in collect_modules(root).items():
        if not any(name == c or name.startswith(c + ".") for c in checked):
            continue
        text = path.read_text(encoding="utf-8")
        lines, tree = text.splitlines(), ast.parse(text, filename=str(path))
        where = path.relative_to(root)
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                            else [_source_module(node, name, path.name == "__init__.py")])
                    said = any(REASON in line.lower() for line in lines[fn.lineno - 1: node.lineno - 1])
                    if not (said and all(m.split(".")[0] in DEFERRABLE for m in mods)):
                        bad.append(f"{where}:{node.lineno}: import of {', '.join(mods)} inside {fn.name}()")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                src = _source_module(node, name, path.name == "__init__.py")
                if src.split(".")[0] in PACKAGES and src != name:
                    bad += [f"{where}:{node.lineno}: private {a.name} from {src}" for a in node.names
                            if a.name.startswith("_") and not a.name.startswith("__")]
    return sorted(bad)


def test_imports_are_at_the_top_and_name_nothing_private():
    assert placement_problems(ROOT) == []


def test_the_checker_fails_on_a_function_import_and_a_private_name(tmp_path):
    files = {
        "robot_assets/__init__.py": "",
        "planner/__init__.py": "",
        "demo/__init__.py": "",
        "fusion/__init__.py": "",
        "fusion/a.py": "def _helper():\n    pass\n",
        "fusion/b.py": "from fusion.a import _helper\n\n\ndef f():\n    from fusion import a\n",
        "fusion/c.py": ("def plot():\n    import matplotlib  # no reason given\n\n\n"
                        "def plot2():\n    # matplotlib deferred on purpose: heavy\n    import matplotlib.pyplot\n"),
        "fusion/d.py": "from . import _x\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert placement_problems(tmp_path) == [
        "fusion/b.py:1: private _helper from fusion.a",
        "fusion/b.py:5: import of fusion inside f()",
        "fusion/c.py:2: import of matplotlib inside plot()",
        "fusion/d.py:1: private _x from fusion",
    ]
