# Sourced by every scripts/*.sh wrapper, so that each follows one pattern:
#
#   source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
#   mmam_prepare                 # set-up (idempotent, quiet) and the ROS + workspace environment
#   mmam_env                     # the environment only (a wrapper that must start fast: no build check)
#   mmam_tool PKG EXE "$@"       # exec one console script through scripts/ros2run
#   mmam_pytest ARGS...          # the project's one pytest command line (plugins, config, import mode)
#
# ROOT is the checkout. A wrapper's first comment block is its --help (mmam_help).
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ROOT

mmam_help() { # print the calling script's first comment block when asked (-h/--help)
    case "${2:-}" in
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$1"; exit 0 ;;
    esac
}

mmam_prepare() {
    bash "$ROOT/scripts/setup.sh" >/dev/null
    mmam_env
}

mmam_env() {
    local had_u=0
    case "$-" in *u*) had_u=1; set +u ;; esac
    # shellcheck disable=SC1091
    source "$ROOT/scripts/env.sh"
    [ "$had_u" -eq 1 ] && set -u
    return 0
}

mmam_tool() {
    local package="$1" executable="$2"
    shift 2
    exec "$ROOT/scripts/ros2run" "$package" "$executable" "$@"
}

mmam_pytest() {
    python -m pytest -p no:cacheprovider --import-mode=importlib -c "$ROOT/pytest.ini" "$@"
}
