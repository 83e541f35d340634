# Source this (bash): mmam_claim_domain [ID] claims a ROS domain for this script's graph.
#
# Domains 215-232 are valid Fast DDS domains on Linux that the graph tests (1-100, claimed
# by mmam_common.graph_harness) never use. A domain is claimed with an exclusive flock on
# ${TMPDIR:-/tmp}/mmam_test_domains/<id>.lock, the same lock files graph_harness uses, held
# on an open file descriptor until the script (and every child it started) exits, so two
# concurrent runs (two demos, a demo and an identification) never share a domain.
# With ID given, that domain is claimed (an error if another run holds it).
# Sets and exports ROS_DOMAIN_ID; returns 1 with a message when nothing can be claimed.
mmam_claim_domain() {
    local lock_dir="${TMPDIR:-/tmp}/mmam_test_domains" requested="${1:-}" candidates d fd
    mkdir -p "$lock_dir"
    if [ -n "$requested" ]; then
        candidates="$requested"
    else
        candidates="$(seq 215 232 | shuf)"
    fi
    for d in $candidates; do
        exec {fd}>"$lock_dir/$d.lock"
        if flock -n "$fd"; then
            export ROS_DOMAIN_ID="$d"
            MMAM_DOMAIN_LOCK_FD="$fd"
            return 0
        fi
        exec {fd}>&-
    done
    if [ -n "$requested" ]; then
        echo "error: ROS domain $requested is in use by another mmam run (lock $lock_dir/$requested.lock)" >&2
    else
        echo "error: every ROS domain 215-232 is in use by other mmam runs" >&2
    fi
    return 1
}
