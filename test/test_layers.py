"""The workspace's layers (docs/architecture.md, "Packages"): who may import whom, and the
pure cores import no rclpy. Read from the sources with ``ast``, so a new module is covered."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

ALLOWED = {
    "mmam_common": {"mmam_msgs"},
    "mmam_plant_sim": {"mmam_common", "mmam_msgs"},
    "mmam_estimator": {"mmam_common", "mmam_msgs", "mmam_bag"},  # estimate_bag reads bags
    "mmam_controller": {"mmam_common", "mmam_msgs", "mmam_plant_sim"},  # the design model
    "mmam_bag": {"mmam_common", "mmam_msgs"},
    "mmam_ident": {"mmam_common", "mmam_msgs", "mmam_plant_sim", "mmam_bag"},
    "mmam_bridge": {"mmam_common", "mmam_msgs", "mmam_plant_sim"},  # the emulator's plant core
    "mmam_experiments": {"mmam_common", "mmam_msgs", "mmam_plant_sim", "mmam_estimator", "mmam_controller",
                         "mmam_bag", "mmam_ident", "mmam_bridge", "mmam_loop_host"},
    "mmam_loop_host": {"mmam_common", "mmam_msgs", "mmam_plant_sim", "mmam_bridge", "mmam_estimator",
                       "mmam_controller"},  # the loop's three cores in one thread
    "mmam_testing": {"mmam_common"},
}
"""Allowed mmam imports of each package's code (its tests are free). No one imports
mmam_testing but tests; only mmam_experiments composes the graph."""


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _modules(package: str) -> list[Path]:
    return sorted((REPO / "src" / package / package).rglob("*.py"))


def test_every_package_is_in_the_table():
    packages = {p.name for p in (REPO / "src").iterdir() if (p / "package.xml").exists()} - {"mmam_msgs"}
    assert packages == set(ALLOWED)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_package_imports_only_the_layers_below_it(package):
    bad = []
    for path in _modules(package):
        for name in _imports(path):
            top = name.split(".")[0]
            if top.startswith("mmam_") and top != package and top not in ALLOWED[package]:
                bad.append(f"{path.relative_to(REPO)} imports {name}")
    assert bad == []


def test_the_strict_modules_are_pure():
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    strict = [o for o in config["tool"]["mypy"]["overrides"] if o.get("disallow_untyped_defs")]
    assert strict, "no strict override in pyproject.toml"
    modules = strict[0]["module"]
    assert len(modules) > 40
    impure = []
    for module in modules:
        package, *names = module.split(".")
        path = REPO / "src" / package / package / Path(*names).with_suffix(".py")
        assert path.exists(), module
        if any(n.split(".")[0] == "rclpy" for n in _imports(path)):
            impure.append(module)
    assert impure == []


def _module_name(path: Path) -> str:
    relative = path.relative_to(REPO / "src" / path.relative_to(REPO / "src").parts[0])
    return ".".join(relative.with_suffix("").parts).removesuffix(".__init__")


def _imported_modules(path: Path) -> set[str]:
    """What ``path`` imports, ``from a import b`` counted as ``a`` and ``a.b`` (b may be a module)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (module -> modules it imports), or []."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return []

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return []


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_import_cycle_inside_a_package(package):
    """Deferred imports included: a cycle hidden in a function body is still a cycle (the
    controller's registry of designs, mmam_controller.designs, is what keeps its modules apart)."""
    modules = {_module_name(p): p for p in _modules(package)}
    graph = {name: {m for m in _imported_modules(path) if m in modules and m != name} for name, path in modules.items()}
    assert _cycle(graph) == []


COMMON = REPO / "src" / "mmam_common" / "mmam_common"


def test_the_rig_domain_does_not_import_the_ros_runtime():
    """mmam_common.rig (units, parameters, plausibility, stamps, the time rule) is the floor a
    pure core stands on: it imports neither mmam_common.ros nor rclpy."""
    bad = []
    for path in sorted((COMMON / "rig").glob("*.py")):
        for name in _imports(path):
            if name.startswith("mmam_common.ros") or name.split(".")[0] == "rclpy":
                bad.append(f"{path.relative_to(REPO)} imports {name}")
    assert bad == []


@pytest.mark.graph  # a fresh interpreter: what importing the domain loads
def test_importing_the_rig_domain_loads_no_rclpy():
    modules = ", ".join(f"mmam_common.rig.{p.stem}" for p in sorted((COMMON / "rig").glob("*.py")) if p.stem != "__init__")
    code = f"import sys, {modules}; print(sorted(m for m in sys.modules if m.startswith(('rclpy', 'mmam_common.ros'))))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


EXPERIMENT_LAYERS = {"": {""}, "runners": {"", "runners"}, "studies": {"", "runners", "studies"},
                     "reports": {"", "runners", "studies", "reports"}, "checks": {"", "runners", "studies", "checks"}}
"""What each part of mmam_experiments may import (docs/architecture.md, "The tree"): the root
(case, analysis, closed_loop, simulation, tuning, errors), then runners, studies, reports;
checks stand beside reports."""


def test_the_experiments_parts_import_only_the_parts_below_them():
    root = REPO / "src" / "mmam_experiments" / "mmam_experiments"
    bad = []
    for path in _modules("mmam_experiments"):
        part = path.parent.name if path.parent != root else ""
        for name in _imported_modules(path):
            parts = name.split(".")
            if parts[0] != "mmam_experiments" or len(parts) < 2:
                continue
            target = parts[1] if parts[1] in EXPERIMENT_LAYERS else ""
            if target not in EXPERIMENT_LAYERS[part]:
                bad.append(f"{path.relative_to(REPO)} ({part or 'root'}) imports {name}")
    assert bad == []


@pytest.mark.parametrize("init", sorted((REPO / "src").glob("mmam_*/mmam_*/**/__init__.py")),
                         ids=lambda p: str(p.parent.relative_to(REPO / "src")))
def test_a_package_re_exports_its_api_and_no_name_hides_a_module(init):
    """Each package says what its public API is (``__all__``, as rosbags does); a re-exported
    name never hides a submodule (``from mmam_plant_sim import frequency_response`` is the tool)."""
    if init.parent.name in ("ros", "runners", "studies", "reports", "checks", "mmam_testing"):
        return  # the runtime and the tools: their modules are the API (importing them loads rclpy)
    name = ".".join(init.parent.relative_to(REPO / "src" / init.parent.relative_to(REPO / "src").parts[0]).parts)
    package = importlib.import_module(name)
    assert package.__all__, f"{name}: no __all__"
    assert all(hasattr(package, n) for n in package.__all__)
    submodules = {p.stem for p in init.parent.glob("*.py")} | {p.name for p in init.parent.iterdir() if p.is_dir()}
    assert set(package.__all__) & submodules == set()
    hidden = [s for s in submodules - {"__init__", "__pycache__"}
              if hasattr(package, s) and not isinstance(getattr(package, s), types.ModuleType)]
    assert hidden == []
