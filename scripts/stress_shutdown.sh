#!/usr/bin/env bash
# Start and stop the seven-process graph many times; every node must exit within 2 s of SIGINT
# or SIGTERM, whatever it was doing (starting up, stepping in lockstep, idle after the run).
#
#   scripts/stress_shutdown.sh [--cycles 30] [--out DIR] [--seed 0] [--json]
#
# Exit code 0 when every node of every cycle exited cleanly in time; 1 otherwise (each
# failure on one line). The work is done by `mmam_experiments stress_shutdown`.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec "$ROOT/scripts/ros2run" mmam_experiments stress_shutdown "$@"
