#!/usr/bin/env bash
# Every quantitative claim of the paper paper with the project's number, status and command
# (docs/paper_claims.md):
#
#   scripts/paper_claims.sh [--fast] [--json] [--jobs J]
#
# --fast: only the claims that take seconds. Without it the identification experiments, the
# base PRBS study and two N = 50 ensembles run: several minutes.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_prepare
mmam_tool mmam_experiments paper_claims "$@"
