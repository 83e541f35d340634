"""Every console script resolves the way `ros2 run` resolves it, and imports."""

import configparser
import importlib
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROS2RUN = REPO / "scripts" / "ros2run"


def _entry_points():
    """(package, executable, module, function) for every console script in src/*/setup.cfg."""
    found = []
    for config_file in sorted(REPO.glob("src/*/setup.cfg")):
        config = configparser.ConfigParser()
        config.read(config_file, encoding="utf-8")
        scripts = config.get("options.entry_points", "console_scripts", fallback="")
        for line in filter(None, (s.strip() for s in scripts.splitlines())):
            exe, target = (part.strip() for part in line.split("="))
            module, func = target.split(":")
            found.append((config_file.parent.name, exe, module, func))
    return found


ENTRY_POINTS = _entry_points()


def test_there_are_executables():
    packages = {pkg for pkg, *_ in ENTRY_POINTS}
    assert {"mmam_plant_sim", "mmam_estimator", "mmam_controller", "mmam_bag", "mmam_ident"} <= packages


@pytest.mark.graph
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


@pytest.mark.graph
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


@pytest.mark.graph
def test_arguments_reach_the_executable_unchanged():
    # A bad value for a real tool's option comes back as that tool's own argparse error.
    result = subprocess.run(
        [str(ROS2RUN), "mmam_estimator", "kalman_design", "--period", "-1"], capture_output=True, text=True
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == ["error: argument --period: must be in [1e-05, 1] s, got -1"]


@pytest.mark.graph
def test_a_real_ros2_cli_is_called_with_the_arguments(tmp_path):
    fake_bin = tmp_path / "bin"
    fake_bin.mkdir()
    fake_ros2 = fake_bin / "ros2"
    fake_ros2.write_text(
        "#!/usr/bin/env bash\n"
        'if [ "$1 $2" = "run --help" ]; then exit 0; fi\n'
        "printf '%s\\n' \"$@\"\n"
    )
    fake_ros2.chmod(0o755)
    env = os.environ.copy()
    env["PATH"] = f"{fake_bin}:{env['PATH']}"
    args = ["mmam_plant_sim", "plant", "two words", "--ros-args", "-p", "mode:=wall_clock"]
    result = subprocess.run([str(ROS2RUN), *args], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["run", *args]
    # --which never delegates, and MMAM_NO_ROS2_CLI forces the ament-index path.
    result = subprocess.run([str(ROS2RUN), "--which", "mmam_plant_sim", "plant"], capture_output=True, text=True, env=env)
    assert result.stdout.strip().endswith("lib/mmam_plant_sim/plant")
    env["MMAM_NO_ROS2_CLI"] = "1"
    result = subprocess.run([str(ROS2RUN), "mmam_plant_sim", "nope"], capture_output=True, text=True, env=env)
    assert result.returncode == 1 and "no executable 'nope'" in result.stderr
