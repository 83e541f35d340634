"""The workspace's layers (docs/architecture.md, "Packages"): who may import whom, and the
pure cores import no rclpy. Read from the sources with ``ast``, so a new module is covered."""

from __future__ import annotations

import ast
import tomllib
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
    return sorted((REPO / "src" / package / package).glob("*.py"))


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
        package, name = module.split(".")
        path = REPO / "src" / package / package / f"{name}.py"
        assert path.exists(), module
        if any(n.split(".")[0] == "rclpy" for n in _imports(path)):
            impure.append(module)
    assert impure == []
