#!/usr/bin/env bash
# Write (or, with --check, compare) every results table of docs/ from a fresh run.
#
#   scripts/reproduce.sh [NAME ...] [--check] [--fast | --slow] [--jobs J]
#
# Each table sits in its doc between `<!-- reproduce:NAME begin ... -->` and
# `<!-- reproduce:NAME end -->`. --fast tables are checked by the test suite, --slow ones by
# the CI smoke (.ci/run). The work is done by `mmam_experiments reproduce`.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_prepare
mmam_tool mmam_experiments reproduce "$@"
