#!/usr/bin/env bash
# The real-time runs against the rig emulator (src/mmam_bridge/test/test_rig_realtime.py):
# the impulse through the emulator within the ensemble's range, 5 % loss / 1 % corruption /
# 2 ms jitter, killing the bridge, killing the emulator. Each run takes 15-30 s of wall time
# and needs a machine that holds the 2 ms loop (docs/hardware_protocol.md "Real-time runs").
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_env
MMAM_RIG_TESTS=1 mmam_pytest "$ROOT/src/mmam_bridge/test/test_rig_realtime.py" "$@"
