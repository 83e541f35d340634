#!/usr/bin/env bash
# The CI smoke of the main job (run by .ci/run after scripts/test.sh):
#   1. the demo in miniature: base, base_integral and mmam as seven separate processes each
#      (beam_view included, mmam/beam recorded), 1.5 s of simulated time, every bag checked for
#      completeness and mmam/beam drawings, no watchdog trip;
#   2. the shutdown stress: the seven-process graph started and stopped 30 times, every node
#      out within 2 s of SIGINT/SIGTERM;
#   3. the slow documentation tables regenerated and compared with the committed ones
#      (scripts/reproduce.sh --check --slow).
# Any hang, lost message, watchdog trip, slow exit or stale table fails it (non-zero exit).
#
#   scripts/smoke.sh [--out DIR]
set -euo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
out="$ROOT/output/smoke"
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="$2"; shift 2;;
        *) echo "smoke: error: unknown argument '$1' (use --out DIR)" >&2; exit 2;;
    esac
done
mmam_prepare
started=$SECONDS
echo "smoke: 1/3 the three modes as separate processes"
"$ROOT/scripts/ros2run" mmam_experiments smoke --duration 1.5 --out "$out/modes"
echo "smoke: 2/3 shutdown stress, 30 cycles"
"$ROOT/scripts/ros2run" mmam_experiments stress_shutdown --cycles 30 --out "$out/stress"
echo "smoke: 3/3 the slow documentation tables"
"$ROOT/scripts/ros2run" mmam_experiments reproduce --check --slow
echo "smoke: passed in $(( SECONDS - started )) s"
