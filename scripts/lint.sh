#!/usr/bin/env bash
# Lint and type checks of the whole workspace; run by scripts/test.sh (a finding fails it).
#
#   scripts/lint.sh
#
# 1. ruff (settings in pyproject.toml [tool.ruff]): pyflakes, pycodestyle, import order,
#    bugbear, pyupgrade, over src/, test/ and scripts/.
# 2. mypy (pyproject.toml [tool.mypy]) over every package: default mode everywhere, strict on
#    the pure cores (the per-module overrides list them).
# Assumes the set-up has run (scripts/test.sh does it first).
set -uo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_env
cd "$ROOT"
status=0
echo "lint: ruff"
python -m ruff check src test scripts || status=1
echo "lint: mypy"
packages=()
mypypath=""
for dir in src/mmam_*/; do
    name="$(basename "$dir")"
    [ "$name" = "mmam_msgs" ] && continue
    packages+=(-p "$name")
    mypypath="${mypypath:+$mypypath:}$ROOT/$dir"
done
MYPYPATH="$mypypath" python -m mypy --python-executable "$(command -v python)" "${packages[@]}" || status=1
if [ "$status" -ne 0 ]; then
    echo "lint: FAILED (see the findings above)" >&2
else
    echo "lint: ok"
fi
exit "$status"
