#!/usr/bin/env bash
# The 10-minute soak in simulated time (test/faults/test_graph_soak.py, pytest marker `soak`):
# the whole lockstep graph in one process; checks message counts (every step answered, no
# watchdog step, no rejected input) and flat memory (RSS growth from minute 1 to the end
# below 20 MB). Prints the figures ("soak: {...}"). MMAM_SOAK_S=60 for a shorter run.
# Takes about 20-40 min of wall time (a few hundred steps per second; docs/reliability.md).
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_env
cd "$ROOT"
# The per-test timeout of pytest.ini is for the CI suite; the soak sets its own safety net.
mmam_pytest -m soak -s -q -o timeout=0 test/faults/test_graph_soak.py "$@"
