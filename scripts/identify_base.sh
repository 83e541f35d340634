#!/usr/bin/env bash
# Section 4.2: identify the slide base (J, B2) from a PRBS on the base motor.
# Same workflow and options as identify_actuator.sh (see its header), with --experiment base:
# PRBS +/-5 V on V_b with a 10 ms clock (5 x 2 ms) by default, slide free, output X from the
# encoder, results in output/identify_base/.
set -euo pipefail
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/identify_actuator.sh" --experiment base "$@"
