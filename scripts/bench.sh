#!/usr/bin/env bash
# The graph's speed against the limit measured in the same run (docs/benchmarks.md, "The graph"):
#
#   scripts/bench.sh [--quick] [--json] [--write-docs] [--load N]
#
# --quick: under 3 minutes (shorter runs, no load or transport rows). --json: one object with
# lockstep_one_process_rtf, lockstep_one_process_limit_rtf, lockstep_processes_rtf,
# wall_clock_latency_p99_ms, wall_clock_missed_fraction, plant_step_nonlinear_us and the rest.
# --write-docs: the tables into docs/benchmarks.md. Timings, not tests.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_prepare
mmam_tool mmam_experiments bench "$@"
