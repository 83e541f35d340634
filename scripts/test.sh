#!/usr/bin/env bash
# Run every test of the project: set-up first (idempotent), then the packages' unit tests
# (src/*/test) and the graph-level tests (test/), then the lint and type checks
# (scripts/lint.sh: ruff, mypy). Prints pytest's summary; exits non-zero on any test failure,
# any lint or type finding, or when no test ran. Extra arguments go to pytest (e.g. -k
# estimator; the lint still runs).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
# shellcheck disable=SC1091
set +u; source scripts/env.sh; set -u
set +e
python -m pytest -p no:cacheprovider --import-mode=importlib -c "$ROOT/pytest.ini" \
    src/*/test test "$@"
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
