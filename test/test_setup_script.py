"""scripts/setup.sh turns a failed colcon build into the failed packages and the error lines.

The logs below are excerpts of real failed builds of this workspace (a malformed .msg field,
a missing CMake dependency), as colcon writes them to log/setup/colcon.log.
"""

import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / "scripts" / "setup.sh"

ROSIDL_FAILURE = """\
-- Found std_msgs: 5.3.6 (/w/.venv/share/std_msgs/cmake)
CMake Error at /w/.venv/share/rosidl_adapter/cmake/rosidl_adapt_interfaces.cmake:57 (message):
  execute_process(/w/.venv/bin/python -m rosidl_adapter
  --package-name mmam_msgs --arguments-file
  /w/build/mmam_msgs/rosidl_adapter__arguments__mmam_msgs.json) returned
  error code 1:

  Error processing 'float64 bad field name!' of 'mmam_msgs/LvdtStroke':
  'value 'field name!' can not be converted to type 'float64': must be a
  floating point number using '.' as the separator'

  Traceback (most recent call last):

    File "/w/.venv/lib/python3.11/site-packages/rosidl_adapter/parser.py", line 730, in parse_primitive_value_string
      return float(value_string)
             ^^^^^^^^^^^^^^^^^^^

  ValueError: could not convert string to float: 'field name!'

Call Stack (most recent call first):
  /w/.venv/share/rosidl_cmake/cmake/rosidl_generate_interfaces.cmake:132 (rosidl_adapt_interfaces)
  CMakeLists.txt:8 (rosidl_generate_interfaces)


-- Configuring incomplete, errors occurred!
---
Failed   <<< mmam_msgs [10.8s, exited with code 1]

Summary: 0 packages finished [14.5s]
  1 package failed: mmam_msgs
"""

MISSING_DEPENDENCY = """\
CMake Error at CMakeLists.txt:7 (find_package):
  By not providing "Findno_such_dependency.cmake" in CMAKE_MODULE_PATH this
  project has asked CMake to find a package configuration file provided by
  "no_such_dependency", but CMake did not find one.

Call Stack (most recent call first):
  CMakeLists.txt:7 (find_package)

Failed   <<< mmam_msgs [3.1s, exited with code 1]
Finished <<< mmam_common [2.0s]
"""


def explain(tmp_path, text):
    log = tmp_path / "colcon.log"
    log.write_text(text)
    result = subprocess.run(["bash", str(SETUP), "--explain-log", str(log)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()


def test_a_bad_message_field_is_named_without_the_cmake_trace(tmp_path):
    lines = explain(tmp_path, ROSIDL_FAILURE)
    assert lines[0] == "setup: package(s) that failed to build: mmam_msgs"
    assert lines[1] == "setup: cause:"
    assert lines[2] == (
        "    Error processing 'float64 bad field name!' of 'mmam_msgs/LvdtStroke': 'value 'field name!'"
        " can not be converted to type 'float64': must be a floating point number using '.' as the separator'"
    )
    text = "\n".join(lines)
    assert "execute_process" not in text and "Call Stack" not in text and "rosidl_adapt_interfaces" not in text


def test_a_missing_dependency_is_one_line(tmp_path):
    lines = explain(tmp_path, MISSING_DEPENDENCY)
    assert lines[0] == "setup: package(s) that failed to build: mmam_msgs"
    assert lines[2].startswith('    CMake Error at CMakeLists.txt:7 (find_package): By not providing "Findno_such')
    assert lines[2].endswith("but CMake did not find one.")
    assert len(lines) == 3


def test_a_log_without_a_recognised_error_falls_back_to_its_tail(tmp_path):
    lines = explain(tmp_path, "".join(f"line {i}\n" for i in range(40)))
    assert lines[0] == "setup: last lines of the log:"
    assert lines[1:] == [f"    line {i}" for i in range(25, 40)]


def test_bad_arguments_are_one_error_line():
    result = subprocess.run(["bash", str(SETUP), "--bogus"], capture_output=True, text=True)
    assert result.returncode == 1
    assert result.stderr == "setup: ERROR: usage: setup.sh [--explain-log COLCON_LOG] (got: --bogus)\n"
