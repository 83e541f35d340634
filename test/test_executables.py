"""Every console script resolves the way `ros2 run` resolves it, and imports."""

import ast
import importlib
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROS2RUN = REPO / "scripts" / "ros2run"


def _entry_points():
    """(package, executable, module, function) for every console script in src/*/setup.py."""
    found = []
    for setup in sorted(REPO.glob("src/*/setup.py")):
        tree = ast.parse(setup.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values):
                    if isinstance(key, ast.Constant) and key.value == "console_scripts":
                        for item in value.elts:
                            exe, target = (part.strip() for part in item.value.split("="))
                            module, func = target.split(":")
                            found.append((setup.parent.name, exe, module, func))
    return found


ENTRY_POINTS = _entry_points()


def test_there_are_executables():
    packages = {pkg for pkg, *_ in ENTRY_POINTS}
    assert {"mmam_plant_sim", "mmam_estimator", "mmam_controller", "mmam_bag", "mmam_ident"} <= packages


@pytest.mark.parametrize(("pkg", "exe", "module", "func"), ENTRY_POINTS, ids=lambda v: str(v))
def test_executable_resolves_in_lib_pkg(pkg, exe, module, func):
    result = subprocess.run(
        [str(ROS2RUN), "--which", pkg, exe], capture_output=True, text=True, env=os.environ.copy()
    )
    assert result.returncode == 0, result.stderr
    path = Path(result.stdout.strip())
    assert path.parent.name == pkg and path.parent.parent.name == "lib"
    assert path.name == exe and os.access(path, os.X_OK)
    assert callable(getattr(importlib.import_module(module), func))


def test_unknown_package_and_executable_are_clear_errors():
    result = subprocess.run([str(ROS2RUN), "no_such_pkg", "x"], capture_output=True, text=True)
    assert result.returncode == 1
    assert "package 'no_such_pkg' not found" in result.stderr
    result = subprocess.run([str(ROS2RUN), "mmam_plant_sim", "nope"], capture_output=True, text=True)
    assert result.returncode == 1
    assert "no executable 'nope' in package 'mmam_plant_sim'" in result.stderr
    assert "plant" in result.stderr  # lists what it has
    result = subprocess.run([str(ROS2RUN), "only_one"], capture_output=True, text=True)
    assert result.returncode == 2 and "usage" in result.stderr
