#!/usr/bin/env bash
# Start and stop the seven-process graph many times; every node must exit within 2 s of SIGINT
# or SIGTERM, whatever it was doing (starting up, stepping in lockstep, idle after the run).
#
#   scripts/stress_shutdown.sh [--cycles 30] [--out DIR] [--seed 0] [--json]
#
# Exit code 0 when every node of every cycle exited cleanly in time; 1 otherwise (each
# failure on one line). The work is done by `mmam_experiments stress_shutdown`.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_prepare
mmam_tool mmam_experiments stress_shutdown "$@"
