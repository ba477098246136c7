"""The import graph of the package, read with ast (docs/architecture.md).

Imports flow one way: demo -> planner -> fusion, and each of them -> robot_assets.
Nothing in fusion/ imports planner/ or demo/, nothing in planner/ imports demo/,
robot_assets/ imports none of them, and no two modules import each other, however
indirectly (an import inside a function counts: it is the same dependency, only
later).  fusion/ imports no PyBullet, OMPL or OpenCV; only demo/cli/ holds
command-line code.  The checker is tested on a deliberate cycle and a deliberate
wrong-direction import, so that it is known to fail when it should.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("robot_assets", "fusion", "planner", "demo")
# What each package may import besides itself: one direction, no way back.
ALLOWED = {
    "robot_assets": set(),
    "fusion": {"robot_assets"},
    "planner": {"fusion", "robot_assets"},
    "demo": {"planner", "fusion", "robot_assets"},
}
# Third-party modules a package must not import.
FORBIDDEN_THIRD_PARTY = {"fusion": {"pybullet", "pybullet_data", "ompl", "cv2"}}
CLI_PACKAGE = "demo.cli"
CLI_MARKERS = {"argparse"}  # imported only by the command line (and robot_assets' build script)
CLI_EXEMPT = {"robot_assets.build_urdfs"}  # a build script, run by hand, imported by no runtime code


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def collect_modules(root: Path, packages=PACKAGES) -> dict[str, Path]:
    mods = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            mods[module_name(root, path)] = path
    return mods


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> tuple[set[str], set[str]]:
    """(project modules imported, top-level third-party names imported) by one module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    here = name if is_pkg else name.rpartition(".")[0]
    project, external = set(), set()

    def add(target: str) -> None:
        top = target.split(".")[0]
        if top in PACKAGES:
            # the longest prefix that is a module of the project
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                project.add(target)
        else:
            external.add(top)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            for a in node.names:
                full = f"{src}.{a.name}"
                add(full if full in modules else src)  # a submodule, or a name in src
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                add(node.args[0].value)
    return project, external


def import_graph(root: Path, packages=PACKAGES):
    modules = collect_modules(root, packages)
    graph, external = {}, {}
    for name, path in modules.items():
        graph[name], external[name] = imports_of(name, path, modules)
    return graph, external


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), sorted."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def wrong_direction(graph: dict[str, set[str]], allowed=ALLOWED) -> list[str]:
    bad = []
    for src, targets in sorted(graph.items()):
        a = src.split(".")[0]
        for dst in sorted(targets):
            b = dst.split(".")[0]
            if b != a and b not in allowed[a]:
                bad.append(f"{src} -> {dst}")
    return bad


def forbidden_imports(external: dict[str, set[str]]) -> list[str]:
    bad = []
    for src, names in sorted(external.items()):
        banned = FORBIDDEN_THIRD_PARTY.get(src.split(".")[0], set())
        bad += [f"{src} imports {n}" for n in sorted(names & banned)]
        if (names & CLI_MARKERS and src != CLI_PACKAGE and not src.startswith(CLI_PACKAGE + ".")
                and src not in CLI_EXEMPT):
            bad.append(f"{src} is command-line code outside {CLI_PACKAGE}")
    return bad


@pytest.fixture(scope="module")
def project_graph():
    return import_graph(ROOT)


def test_the_graph_is_read(project_graph):
    graph, _ = project_graph
    # A sample of edges that must be seen, whatever the import style.
    assert "fusion.filter.bayes" in graph["fusion.filter.replay"]  # from fusion.filter import bayes
    assert "fusion.config" in graph["fusion.filter.replay"]  # from fusion.config import NAME
    assert "demo.cli.main" in graph["demo.cli"]
    assert any(t.startswith("planner") for t in graph["demo.loop.interactive_robot"])
    assert len(graph) > 60


def test_no_cycles(project_graph):
    assert cycles(project_graph[0]) == []


def test_imports_flow_one_way(project_graph):
    assert wrong_direction(project_graph[0]) == []


def test_fusion_is_estimation_only_and_the_command_line_lives_in_one_package(project_graph):
    assert forbidden_imports(project_graph[1]) == []
    modules = collect_modules(ROOT)
    assert not [m for m in modules if m.startswith("fusion.") and "simulat" in m]
    cli_named = [m for m in modules if m.rpartition(".")[2] in ("cli", "__main__") or m.endswith("_cli")]
    assert not [m for m in cli_named if not m.startswith(CLI_PACKAGE)]


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_fails_on_a_deliberate_cycle_and_a_wrong_direction(tmp_path):
    _write(tmp_path, {
        "robot_assets/__init__.py": "",
        "fusion/__init__.py": "",
        "fusion/a.py": "from fusion import b\n",
        "fusion/b.py": "def f():\n    from fusion.a import g  # hidden in a function: still a cycle\n",
        "fusion/c.py": "import pybullet\nfrom planner.world import World  # fusion -> planner: against the flow\n",
        "fusion/d.py": "from . import a\n",  # relative import, no cycle
        "planner/__init__.py": "",
        "planner/world.py": "from fusion import d\n",
        "demo/__init__.py": "",
        "demo/tool.py": "import argparse\n",
    })
    graph, external = import_graph(tmp_path)
    assert cycles(graph) == [["fusion.a", "fusion.b"]]
    assert wrong_direction(graph) == ["fusion.c -> planner.world"]
    assert graph["fusion.d"] == {"fusion.a"}
    assert forbidden_imports(external) == ["demo.tool is command-line code outside demo.cli",
                                           "fusion.c imports pybullet"]
    # and the clean parts pass: remove the two faults, nothing is left
    _write(tmp_path, {"fusion/b.py": "", "fusion/c.py": "", "demo/tool.py": ""})
    graph, external = import_graph(tmp_path)
    assert cycles(graph) == [] and wrong_direction(graph) == [] and forbidden_imports(external) == []
