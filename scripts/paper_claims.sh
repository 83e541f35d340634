#!/usr/bin/env bash
# Every quantitative claim of the seed paper with the project's number, status and command
# (docs/paper_claims.md):
#
#   scripts/paper_claims.sh [--fast] [--json] [--jobs J]
#
# --fast: only the claims that take seconds. Without it the identification experiments, the
# base PRBS study and two N = 50 ensembles run: several minutes.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec "$ROOT/scripts/ros2run" mmam_experiments paper_claims "$@"
