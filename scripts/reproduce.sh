#!/usr/bin/env bash
# Write (or, with --check, compare) every results table of docs/ from a fresh run.
#
#   scripts/reproduce.sh [NAME ...] [--check] [--fast | --slow] [--jobs J]
#
# Each table sits in its doc between `<!-- reproduce:NAME begin ... -->` and
# `<!-- reproduce:NAME end -->`. --fast tables are checked by the test suite, --slow ones by
# the CI smoke (.ci/run). The work is done by `mmam_experiments reproduce`.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec "$ROOT/scripts/ros2run" mmam_experiments reproduce "$@"
