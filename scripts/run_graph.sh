#!/usr/bin/env bash
# Run the whole MMAM graph as separate processes (no launch system), record it, stop it.
#
#   scripts/run_graph.sh --mode base|base_integral|mmam --out DIR [--duration S]
#                        [--impulse NS] [--strike-time S] [--domain ID] [--timeout S]
#                        [-- CONTROLLER_ROS_ARGS...]
#
# Starts, each with scripts/ros2run and its own log in DIR/logs/:
#   recorder (mmam_bag), estimator, controller, accelerometer, vision, then the plant, which
#   owns /clock, runs in lockstep, strikes the tip at --strike-time and exits at --duration.
# Then stops the others with SIGINT (SIGKILL after 15 s, reported) and checks exit codes.
# The bag is DIR/bag. Anything after `--` is appended to the controller's --ros-args
# (e.g. -- -p q1:=2.0 -p r1:=10.0).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
mode=""; out=""; duration=5.0; impulse=0.05; strike_time=0.5; domain=""; timeout_s=600
extra=()
while [ $# -gt 0 ]; do
    case "$1" in
        --mode) mode="$2"; shift 2;;
        --out) out="$2"; shift 2;;
        --duration) duration="$2"; shift 2;;
        --impulse) impulse="$2"; shift 2;;
        --strike-time) strike_time="$2"; shift 2;;
        --domain) domain="$2"; shift 2;;
        --timeout) timeout_s="$2"; shift 2;;
        --) shift; extra=("$@"); break;;
        *) echo "run_graph: error: unknown argument '$1'" >&2; exit 2;;
    esac
done
case "$mode" in base|base_integral|mmam) ;; *) echo "run_graph: error: --mode must be base, base_integral or mmam" >&2; exit 2;; esac
[ -n "$out" ] || { echo "run_graph: error: --out DIR is required" >&2; exit 2; }
if [ -e "$out/bag" ]; then echo "run_graph: error: $out/bag exists; choose another --out" >&2; exit 2; fi
as_float() { # ROS parameters are typed: "2" would be an integer, the nodes want doubles
    case "$1" in *[.eE]*) printf '%s' "$1";; *) printf '%s.0' "$1";; esac
}
duration="$(as_float "$duration")"; impulse="$(as_float "$impulse")"; strike_time="$(as_float "$strike_time")"
mkdir -p "$out/logs"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
[[ "$timeout_s" =~ ^[0-9]+$ ]] || { echo "run_graph: error: --timeout must be whole seconds" >&2; exit 2; }
# A ROS domain of our own for the whole run, locked against concurrent runs (lib/domain.sh).
# shellcheck disable=SC1091
source "$ROOT/scripts/lib/domain.sh"
mmam_claim_domain "$domain" || exit 2
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
params="$ROOT/config/nodes.yaml"
clamp=false; [ "$mode" = "mmam" ] || clamp=true

declare -A pids=()
start() { # start NAME PKG EXE ROS_ARGS...
    local name="$1" pkg="$2" exe="$3"; shift 3
    "$ROOT/scripts/ros2run" "$pkg" "$exe" --ros-args --params-file "$params" "$@" \
        >"$out/logs/$name.log" 2>&1 &
    pids[$name]=$!
}
stop_all() {
    local name
    for name in "${!pids[@]}"; do kill -INT "${pids[$name]}" 2>/dev/null || true; done
}
trap 'stop_all' INT TERM

echo "run_graph: mode $mode, ${duration} s, impulse ${impulse} N s at ${strike_time} s, ROS_DOMAIN_ID $ROS_DOMAIN_ID, logs in $out/logs"
start recorder mmam_bag recorder -p use_sim_time:=true -p output:="$out/bag"
# vision_wait_timeout_s below the controller's input_timeout_s: a late vision sample must not
# look like a dead estimator.
start estimator mmam_estimator estimator -p use_sim_time:=true -p vision_wait_timeout_s:=1.5
# input_timeout_s: separate processes on a loaded machine can lag far more than 0.25 s.
start controller mmam_controller controller -p use_sim_time:=true -p mode:="$mode" -p input_timeout_s:=2.0 "${extra[@]}"
start accelerometer mmam_plant_sim accelerometer -p use_sim_time:=true
start vision mmam_plant_sim vision -p use_sim_time:=true
# Step 0 waits until every endpoint of these nodes has matched all its peers (the start-up
# handshake, docs/architecture.md): the bag then holds every message from step 0.
start plant mmam_plant_sim plant -p mode:=lockstep -p stop_after_s:="$duration" -p exit_on_stop:=true \
    -p clamp_proof_mass:="$clamp" -p strike_time_s:="$strike_time" -p strike_impulse_Ns:="$impulse" \
    -p wait_for_nodes:=recorder,estimator,controller,accelerometer,vision

status=0
plant_rc=0
# A stalled graph must not hang the caller: stop the plant after --timeout wall seconds.
timed_out=""
deadline=$(( SECONDS + timeout_s ))
while kill -0 "${pids[plant]}" 2>/dev/null; do
    if [ "$SECONDS" -ge "$deadline" ]; then
        timed_out=1
        kill -INT "${pids[plant]}" 2>/dev/null || true
        break
    fi
    sleep 0.2
done
wait "${pids[plant]}" || plant_rc=$?
unset 'pids[plant]'
if [ -n "$timed_out" ]; then
    echo "run_graph: ERROR: the graph did not finish ${duration} s of sim time within ${timeout_s} s of wall time; stopped (see $out/logs)" >&2
    status=1
elif [ "$plant_rc" -ne 0 ]; then
    echo "run_graph: ERROR: plant exited with $plant_rc (see $out/logs/plant.log)" >&2
    status=1
fi
stop_all
for name in "${!pids[@]}"; do
    pid="${pids[$name]}"
    for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        echo "run_graph: ERROR: $name did not stop on SIGINT within 15 s; killed" >&2
        kill -KILL "$pid" 2>/dev/null || true
        status=1
    fi
    rc=0; wait "$pid" || rc=$?
    if [ "$rc" -ne 0 ] && [ "$rc" -ne 130 ]; then
        echo "run_graph: ERROR: $name exited with $rc (see $out/logs/$name.log)" >&2
        status=1
    fi
done
trap - INT TERM
if [ "$status" -ne 0 ]; then
    echo "run_graph: FAILED (mode $mode): see the errors above and $out/logs" >&2
else
    echo "run_graph: all nodes stopped; bag in $out/bag"
fi
exit "$status"
