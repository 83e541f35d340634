#!/usr/bin/env bash
# The graph against a rig over the frame protocol (docs/hardware_protocol.md): by default the
# rig emulator (the plant core behind the protocol, 2 ms real time, loopback UDP), with the
# recorder and the loop host (bridge, estimator and controller cores in one thread; --layout nodes:
# the three nodes). Strikes the tip and
# prints the demo's metrics from the emulator's truth log, the bridge's counts and latencies.
#
#   scripts/run_rig.sh            (mode mmam, the loop host, output under output/rig/<date-time>)
#   scripts/run_rig.sh --mode mmam --out output/rig/x [--layout nodes] [--loss 0.05 --corrupt 0.01 --jitter 0.002] [--json]
#
# The work is done by `mmam_experiments run_rig` (--help for every option).
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_env
mmam_tool mmam_experiments run_rig "$@"
