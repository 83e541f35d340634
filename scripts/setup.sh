#!/usr/bin/env bash
# Idempotent set-up of the mmam workspace on a fresh machine.
#
# - With a real ROS 2 Jazzy install (/opt/ros/jazzy, or $MMAM_ROS_SETUP naming its setup.bash),
#   it uses that, plus .venv/ (--system-site-packages) for requirements-system.txt.
# - Otherwise it creates .venv/ in the repo and installs ROS 2 Jazzy from PyPI wheels
#   (pinned in requirements.txt), then applies the work-arounds of
#   shared/notes/ros2-jazzy-from-pypi.md (CMake export paths, COLCON_IGNORE).
# - Then `colcon build` of src/. A second run with nothing changed skips every step.
#
# Each step logs to log/setup/<step>.log; a failing step prints what failed and why (for the
# build: the failed packages and the error lines, not colcon's CMake trace), and exits 1.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
LOG_DIR="$ROOT/log/setup"
mkdir -p "$LOG_DIR"
ROS_DISTRO_SETUP="${MMAM_ROS_SETUP:-/opt/ros/jazzy/setup.bash}"
VENV="$ROOT/.venv"
PYTHON_BIN="${MMAM_PYTHON:-python3}"

say() { printf 'setup: %s\n' "$*"; }
fail() { printf 'setup: ERROR: %s\n' "$*" >&2; exit 1; }

# run_step NAME DESCRIPTION CMD... : run CMD with output to a log; on failure explain.
run_step() {
    local name="$1" what="$2"; shift 2
    local log="$LOG_DIR/$name.log"
    say "$what ..."
    if ! "$@" >"$log" 2>&1; then
        printf 'setup: ERROR: step "%s" failed (%s).\n' "$name" "$what" >&2
        if [ "$name" = colcon ]; then
            explain_build_failure "$log" >&2
        else
            printf 'setup: last lines of the log:\n' >&2
            tail -n 15 "$log" | sed 's/^/    /' >&2
        fi
        printf 'setup: full log: %s\n' "${log#"$ROOT"/}" >&2
        exit 1
    fi
}

# explain_build_failure LOG : the failed packages and the few lines that say why, instead of
# colcon's CMake/Python traces (which stay in the log).
explain_build_failure() {
    local log="$1" failed causes
    failed="$(sed -n 's/^Failed *<<< \([^ ]*\).*/\1/p' "$log" | sort -u | paste -sd' ' -)"
    [ -n "$failed" ] && printf 'setup: package(s) that failed to build: %s\n' "$failed"
    # A cause is a paragraph (joined up to the next blank line) that starts with a rosidl
    # "Error processing", a Python exception line, an "error:" line, or a CMake error raised
    # by a CMakeLists.txt of this workspace (not by a CMake module of the ROS install).
    causes="$(awk '
        function flush() { if (para != "" && !(para in seen)) { seen[para] = 1; out[n++] = para } para = ""; grab = 0 }
        /^[[:space:]]*$/ || /^\[[0-9.]+s\]/ { flush() }
        /^[[:space:]]*$/ { next }
        grab { line = $0; sub(/^[[:space:]]+/, "", line); para = para " " line; next }
        /Error processing / || /^[[:space:]]*[A-Za-z_][A-Za-z0-9_.]*(Error|Exception|Invalid[A-Za-z]*): / \
            || /(^|[[:space:]])error: / || /^CMake Error at ([^\/]|\/.*\/src\/)/ {
            flush(); line = $0; sub(/^[[:space:]]+/, "", line); para = line; grab = 1; next }
        END { flush(); for (i = 0; i < n && i < 6; i++) { s = out[i]; if (length(s) > 400) s = substr(s, 1, 400) " ..."; print s } }
    ' "$log")"
    if [ -n "$causes" ]; then
        printf 'setup: cause:\n'
        printf '%s\n' "$causes" | sed 's/^/    /'
    else
        printf 'setup: last lines of the log:\n'
        tail -n 15 "$log" | sed 's/^/    /'
    fi
}

# `setup.sh --explain-log LOG` prints the summary a failed build gets, for a colcon log.
if [ "${1:-}" = "--explain-log" ]; then
    [ -f "${2:-}" ] || fail "usage: setup.sh [--explain-log COLCON_LOG]"
    explain_build_failure "$2"
    exit 0
fi
[ $# -eq 0 ] || fail "usage: setup.sh [--explain-log COLCON_LOG] (got: $*)"

# One set-up at a time per checkout (parallel test runs would otherwise collide in colcon).
exec 9>"$LOG_DIR/.lock"
if ! flock -n 9; then
    printf 'setup: waiting for another set-up of this checkout to finish ...\n'
    flock 9
fi

tree_hash() { # hash of every file that affects the build, and of the Python it builds with
    { echo "$MODE $PY"
      find src config requirements.txt requirements-system.txt constraints.txt -type f \
          ! -path '*/__pycache__/*' ! -name '*.pyc' -print0 | sort -z | xargs -0 sha1sum
    } | sha1sum | cut -d' ' -f1
}

if [ -f "$ROS_DISTRO_SETUP" ]; then
    MODE=system
    say "using the ROS 2 install at $(dirname "$ROS_DISTRO_SETUP")"
    set +u; source "$ROS_DISTRO_SETUP"; set -u
    SYS_PY="$(command -v python3)" || fail "python3 not found after sourcing $ROS_DISTRO_SETUP"
    # The project's extra Python packages go into .venv, which sees the ROS install's packages
    # (--system-site-packages + the PYTHONPATH set by the ROS setup): pip may not write to the
    # system Python (PEP 668 on Ubuntu 24.04), and the executables' shebangs then name .venv's
    # python, which finds both. (ROS 2 docs, "Using Python packages with ROS 2".)
    if [ "$(cat "$VENV/.mmam-mode" 2>/dev/null)" != system ] || [ ! -x "$VENV/bin/python" ]; then
        rm -rf "$VENV"
        run_step venv "creating .venv on top of the ROS install's Python ($SYS_PY)" \
            "$SYS_PY" -m venv --system-site-packages "$VENV"
        echo system >"$VENV/.mmam-mode"
    fi
    PY="$VENV/bin/python"
    req_hash="$(sha1sum <requirements-system.txt | cut -d' ' -f1)"
    if [ "$(cat "$VENV/.mmam-requirements" 2>/dev/null)" != "$req_hash" ]; then
        # Keep the ROS install's numpy: its message extensions are built against it.
        numpy_pin="$("$PY" -c 'import numpy; print("numpy==" + numpy.__version__)' 2>/dev/null || echo numpy)"
        run_step pip "installing the project's Python packages (requirements-system.txt, $numpy_pin)" \
            "$PY" -m pip install --disable-pip-version-check -r requirements-system.txt "$numpy_pin"
        echo "$req_hash" >"$VENV/.mmam-requirements"
    else
        say "Python packages up to date"
    fi
    "$PY" -c 'import rclpy' 2>/dev/null || fail "rclpy does not import after sourcing $ROS_DISTRO_SETUP (is it a ROS 2 Jazzy install?)"
else
    MODE=venv
    command -v "$PYTHON_BIN" >/dev/null || fail "$PYTHON_BIN not found; install Python 3.11"
    pyver="$("$PYTHON_BIN" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    case "$pyver" in 3.10|3.11|3.12|3.13) ;; *) fail "Python $pyver: the ROS 2 Jazzy wheels need 3.10-3.13";; esac
    if [ "$(cat "$VENV/.mmam-mode" 2>/dev/null || echo venv)" != venv ]; then
        rm -rf "$VENV"  # made for a ROS install that is gone
    fi
    if [ ! -x "$VENV/bin/python" ]; then
        run_step venv "creating virtual environment .venv (Python $pyver)" "$PYTHON_BIN" -m venv "$VENV"
        echo venv >"$VENV/.mmam-mode"
    fi
    PY="$VENV/bin/python"
    req_hash="$(cat requirements.txt constraints.txt | sha1sum | cut -d' ' -f1)"
    if [ "$(cat "$VENV/.mmam-requirements" 2>/dev/null)" != "$req_hash" ]; then
        run_step pip "installing ROS 2 Jazzy and Python packages from PyPI (requirements.txt)" \
            "$PY" -m pip install --disable-pip-version-check -r requirements.txt
        rm -f "$VENV/.mmam-cmake-fixed"
        echo "$req_hash" >"$VENV/.mmam-requirements"
    else
        say "Python packages up to date"
    fi
    if [ ! -f "$VENV/.mmam-cmake-fixed" ]; then
        run_step cmake-fix "rewriting build-machine paths in the wheels' CMake files" \
            "$PY" "$ROOT/scripts/fix_wheel_cmake.py" "$VENV"
        touch "$VENV/.mmam-cmake-fixed"
    fi
    export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
fi
touch "$VENV/COLCON_IGNORE"
# shellcheck disable=SC1091
set +u; VIRTUAL_ENV_DISABLE_PROMPT=1 source "$VENV/bin/activate"; set -u

# colcon runs under .venv's python, so installed console scripts name it in their shebang.
"$PY" -c 'import colcon_core' 2>/dev/null \
    || fail "colcon not found (mode $MODE); install it (apt install python3-colcon-common-extensions, or pip install colcon-common-extensions)"
h="$(tree_hash)"
if [ -f install/setup.bash ] && [ "$(cat install/.mmam-build-hash 2>/dev/null)" = "$h" ]; then
    say "workspace up to date (nothing changed since the last build)"
else
    run_step colcon "building the workspace (colcon build)" \
        "$PY" -m colcon build --base-paths src --symlink-install --event-handlers console_direct+ \
        --cmake-args "-DPython3_EXECUTABLE=$PY" -DBUILD_TESTING=OFF
    echo "$h" >install/.mmam-build-hash
fi
# The sweeps' compiled loop (mmam_experiments.fast_loop, numba): compile it into its cache once here,
# so that no test, demo or sweep pays the compile (16 s quiet, minutes on a loaded machine). A no-op
# when the cache is current (it loads in about a second).
run_step fast_loop "compiling the sweeps' fast loop (numba cache)" \
    bash -c 'set +u; source install/setup.bash; exec "$0" -c "from mmam_experiments import fast_loop; fast_loop.warm_up()"' "$PY"
say "done ($MODE). Source scripts/env.sh to use the workspace."
