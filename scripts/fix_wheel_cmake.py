"""Rewrite the build machine's paths in the ROS 2 PyPI wheels' CMake export files.

The message wheels' ``share/**/cmake/*.cmake`` files name include paths of the machine they
were built on (``/opt/python/cp311-cp311/include/python3.11`` and that machine's numpy
include dir); CMake configure then fails with "includes non-existent path". This replaces
them with this interpreter's include dir and ``numpy.get_include()``.
(shared/notes/ros2-jazzy-from-pypi.md, pitfall 2.)

Usage: python fix_wheel_cmake.py VENV_PREFIX
"""

import re
import sys
import sysconfig
from pathlib import Path

import numpy


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: fix_wheel_cmake.py VENV_PREFIX", file=sys.stderr)
        return 2
    prefix = Path(sys.argv[1])
    share = prefix / "share"
    if not share.is_dir():
        print(f"fix_wheel_cmake: {share} does not exist", file=sys.stderr)
        return 1
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    numpy_pattern = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(_core|core)/include")
    python_pattern = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
    changed = 0
    for path in share.rglob("*.cmake"):
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        if "/opt/python/" not in text:
            continue
        new = numpy_pattern.sub(np_include, text)
        new = python_pattern.sub(py_include, new)
        if new != text:
            path.write_text(new, encoding="utf-8", errors="surrogateescape")
            changed += 1
    print(f"fix_wheel_cmake: rewrote {changed} files (python include {py_include}, numpy {np_include})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
