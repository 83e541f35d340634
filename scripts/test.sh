#!/usr/bin/env bash
# Run the tests of the project: set-up first (idempotent), then the packages' unit tests
# (src/*/test) and the graph-level tests (test/), then the lint and type checks
# (scripts/lint.sh: ruff, mypy). Prints pytest's summary; exits non-zero on any test failure,
# any lint or type finding, or when no test ran.
#
#   scripts/test.sh [--fast] [PYTEST_ARGS...]
#
# No flag: the whole suite (what the README and CI run). --fast: the inner loop, every test
# not marked `graph` (it starts a ROS graph or a process; conftest.py fails an unmarked one
# that does) or `slow`, then the lint. Extra arguments go to pytest (e.g. -k estimator).
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$ROOT"
tier=()
if [ "${1:-}" = "--fast" ]; then
    tier=(-m "not graph and not slow and not faults_long and not soak")
    shift
fi
mmam_prepare
set +e
mmam_pytest src/*/test test ${tier[@]+"${tier[@]}"} "$@"
code=$?
bash scripts/lint.sh
lint=$?
set -e
if [ "$code" -eq 5 ]; then
    echo "test.sh: ERROR: no test ran" >&2
    exit 1
fi
if [ "$lint" -ne 0 ]; then
    echo "test.sh: ERROR: lint or type check failed (scripts/lint.sh)" >&2
    [ "$code" -ne 0 ] || code=1
fi
exit "$code"
