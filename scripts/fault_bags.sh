#!/usr/bin/env bash
# The full bag-mutation fuzz (issue 13): >= 1000 seeded mutations (MCAP and sqlite3: bit flips,
# byte sets, truncations, inserted/deleted bytes, metadata.yaml edits) through every
# bag-reading tool (bag_check, estimate_bag [--recover], impulse_experiment --from-bag, the
# player, identify). Fails on any silent change, traceback, hang or unclear error.
#
#   scripts/fault_bags.sh            # 1000 mutations, seed 13 (docs/reliability.md, "Bags and tools")
#   MMAM_FAULT_BAGS=2000 scripts/fault_bags.sh
#
# Writes output/faults/bag_fuzz.json (counts per tool and storage, failures) and
# output/faults/bag_fuzz.md (the table), and prints the table. The default suite runs a
# 20-mutation subset (test/faults/test_bag_fuzz.py).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_prepare
cd "$ROOT"
set +e
mmam_pytest -o timeout=0 -m faults_long test/faults/test_bag_fuzz.py -q "$@"
code=$?
set -e
if [ -f "$ROOT/output/faults/bag_fuzz.md" ]; then
    python -c 'import json,sys; d=json.load(open(sys.argv[1])); print("%d mutations (seed %d), %.0f s, %d failures" % (d["mutations"], d["seed"], d["wall_s"], len(d["failures"])))' \
        "$ROOT/output/faults/bag_fuzz.json"
    cat "$ROOT/output/faults/bag_fuzz.md"
fi
exit "$code"
