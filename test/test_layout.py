"""The architecture holds: which package may import which, a core without rclpy, no import circles.

The imports are read from the source with ast (nothing is imported), imports inside functions
included. The allowed table is the one docs/design.md draws ("Packages and what each may
import"); a new edge means either a misplaced module or a deliberate change of that table.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "omni_base"

CORE = "omni_base"
# package -> the omni_base packages its modules may import (besides its own).
MAY_IMPORT: dict[str, set[str]] = {
    CORE: set(),
    "omni_base.sim": {CORE},
    "omni_base.drivers": {CORE, "omni_base.sim"},
    "omni_base.tools": {CORE, "omni_base.sim", "omni_base.drivers"},
    "omni_base.nodes.plumbing": {CORE, "omni_base.sim", "omni_base.drivers", "omni_base.tools"},
    "omni_base.nodes": {
        CORE,
        "omni_base.sim",
        "omni_base.drivers",
        "omni_base.tools",
        "omni_base.nodes.plumbing",
    },
}
# Module-level exceptions, each an edge the package table does not allow: the tools read a params
# file and the parameter table (URDF from the parameters, calibration against the configured
# geometry), which live with the nodes but import no ROS. They are what keeps the package graph
# from being a tree (nodes.plumbing.visualization imports tools.description): moving these two
# modules out of nodes/plumbing would remove the exception.
EXCEPTIONS: dict[str, set[str]] = {
    "omni_base.tools": {
        "omni_base.nodes.plumbing.parameter_spec",
        "omni_base.nodes.plumbing.params_file",
    },
}
# Only these packages may import ROS (rclpy and the message/launch packages).
ROS_PACKAGES = {"omni_base.nodes", "omni_base.nodes.plumbing"}
ROS_MODULES = ("rclpy", "launch", "launch_ros", "ament_index_python", "tf2_ros")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imported_names(path: Path, me: str) -> set[str]:
    """Every dotted name an import statement in the file names, relative imports resolved."""
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def module_graph() -> dict[str, set[str]]:
    """omni_base module -> the omni_base modules it imports (by the longest known prefix)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for me, path in modules.items():
        found = set()
        for name in _imported_names(path, me):
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != me and not me.startswith(name + "."):
                found.add(name)
        graph[me] = found
    return graph


def package_of(module: str) -> str:
    """The architecture's package of a module: the innermost of MAY_IMPORT's keys holding it."""
    candidates = [p for p in MAY_IMPORT if module == p or module.startswith(p + ".")]
    best = max(candidates, key=len)
    if best == CORE and module.count(".") > 1:
        raise AssertionError(f"{module} is in a sub-package the layout table does not know")
    return best


def _strongly_connected():
    """The repository's one Tarjan: firmware/tools/unit_cycles.py, which finds the circles
    between the firmware's translation units (a plain script, so loaded by path)."""
    path = ROOT / "firmware" / "tools" / "unit_cycles.py"
    spec = importlib.util.spec_from_file_location("unit_cycles", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.strongly_connected


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected sets of more than one node, each sorted."""
    return sorted(sorted(group) for group in _strongly_connected()(graph))


def package_graph(exceptions: bool = False) -> dict[str, set[str]]:
    """Package -> the packages its modules import; ``exceptions``: with EXCEPTIONS' edges."""
    graph: dict[str, set[str]] = {p: set() for p in MAY_IMPORT}
    for module, imported in module_graph().items():
        mine = package_of(module)
        for target in imported:
            if exceptions or target not in EXCEPTIONS.get(mine, set()):
                graph[mine].add(package_of(target))
        graph[mine].discard(mine)
    return graph


def test_the_cycle_finder_finds_circles() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a", "d"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"x": {"y"}, "y": set()}) == []


def test_the_graph_reads_imports_of_every_kind() -> None:
    graph = module_graph()
    # absolute import, from-import of a module, and the package's own modules
    assert "omni_base.kinematics" in graph["omni_base.control"]
    assert "omni_base.velocity_loop" in graph["omni_base.sim.batch"]
    assert "omni_base.nodes.plumbing.parameter_spec" in graph["omni_base.nodes.plumbing.ros_docs"]


def test_no_import_circles_between_modules() -> None:
    assert cycles(module_graph()) == []


def test_no_import_circles_between_packages_but_the_documented_exception() -> None:
    assert cycles(package_graph()) == []
    # The exception is the only circle, and it is still there (else drop it from EXCEPTIONS).
    assert cycles(package_graph(exceptions=True)) == [
        ["omni_base.nodes.plumbing", "omni_base.tools"]
    ]


def test_each_package_imports_only_what_the_layout_allows() -> None:
    wrong = []
    for module, imported in sorted(module_graph().items()):
        mine = package_of(module)
        for target in sorted(imported):
            theirs = package_of(target)
            allowed = theirs in MAY_IMPORT[mine] or target in EXCEPTIONS.get(mine, set())
            if theirs != mine and not allowed:
                wrong.append(f"{module} imports {target} ({mine} may not import {theirs})")
    assert not wrong, "\n".join(wrong)


def test_the_allowed_table_is_the_one_design_md_draws() -> None:
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    for package, allowed in MAY_IMPORT.items():
        row = next(
            (line for line in text.splitlines() if line.startswith(f"| `{package}` |")), None
        )
        assert row is not None, f"docs/design.md has no row for {package}"
        cells = [c.strip() for c in row.strip("|").split("|")]
        listed = {name.strip("` ") for name in cells[2].split(",") if name.strip("` —-")}
        assert listed == allowed, (package, listed, allowed)
    for modules in EXCEPTIONS.values():
        for module in modules:
            assert f"`{module}`" in text, f"docs/design.md does not name the exception {module}"


def test_only_the_nodes_import_ros() -> None:
    # The exceptions' targets are imported by rclpy-free tools, so they, what they import and the
    # packages around them must be rclpy-free too.
    graph = module_graph()
    pure: set[str] = set()
    todo = list(set().union(*EXCEPTIONS.values()))
    while todo:
        module = todo.pop()
        if module not in pure:
            pure.add(module)
            parents = [module.rsplit(".", k)[0] for k in range(1, module.count("."))]
            todo.extend([*graph[module], *parents])
    assert "omni_base.nodes.plumbing.conversions" in pure
    wrong = []
    for module, path in _modules().items():
        if package_of(module) in ROS_PACKAGES and module not in pure:
            continue
        for name in _imported_names(path, module):
            top = name.split(".")[0]
            if top in ROS_MODULES or top.endswith(("_msgs", "_srvs", "_interfaces")):
                wrong.append(f"{module} imports {name}")
    assert not wrong, "\n".join(wrong)
