#!/usr/bin/env bash
# Section 4.2: identify the slide base (J, B2) from a PRBS on the base motor.
# Same workflow and options as identify_actuator.sh (see its header), with --experiment base:
# PRBS +/-5 V on V_b, its bit designed from the slide's rise time (Landau's rule: 48 x 2 ms, order 6,
# for 8 s; docs/identification.md), slide free, output X from the
# encoder, results in output/identify_base/.
set -euo pipefail
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/identify_actuator.sh" --experiment base "$@"
