"""scripts/lint.sh's two checkers see what they must: ruff a lint finding, mypy a type error.

They run with the project's own settings (pyproject.toml), on a throw-away file, so a silent
checker (a wrong path, a config that selects nothing) fails here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.graph
def test_ruff_with_the_project_settings_finds_an_unused_import(tmp_path):
    (tmp_path / "pyproject.toml").write_text((REPO / "pyproject.toml").read_text())
    (tmp_path / "bad.py").write_text("import os\n")
    (tmp_path / "good.py").write_text('"""Fine."""\n')
    assert _run("ruff", "check", "good.py", cwd=tmp_path).returncode == 0
    result = _run("ruff", "check", "bad.py", cwd=tmp_path)
    assert result.returncode == 1 and "F401" in result.stdout


@pytest.mark.graph
def test_mypy_finds_a_type_error_and_strict_finds_a_missing_annotation(tmp_path):
    (tmp_path / "typed.py").write_text("def f(x: int) -> int:\n    return x\n\n\nf('a')\n")
    result = _run("mypy", "--no-incremental", "typed.py", cwd=tmp_path)
    assert result.returncode == 1 and "arg-type" in result.stdout
    (tmp_path / "untyped.py").write_text("def g(x):\n    return x\n")
    assert _run("mypy", "--no-incremental", "untyped.py", cwd=tmp_path).returncode == 0
    strict = _run("mypy", "--no-incremental", "--strict", "untyped.py", cwd=tmp_path)
    assert strict.returncode == 1 and "no-untyped-def" in strict.stdout
