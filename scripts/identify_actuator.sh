#!/usr/bin/env bash
# Section 4 identification experiment, end to end: PRBS -> plant (or rig) -> bag -> identify.
#
#   scripts/identify_actuator.sh [options] [-- extra identify arguments]
#   scripts/identify_base.sh     [options]          (same script, --experiment base)
#
# Starts, as separate processes on an isolated ROS_DOMAIN_ID:
#   1. the recorder   (scripts/ros2run mmam_bag recorder) -> <out>/bag
#   2. the PRBS node  (scripts/ros2run mmam_ident prbs), the lockstep command source
#   3. the plant sim  (scripts/ros2run mmam_plant_sim plant, mode lockstep, 8.2 s), with the
#      slide held for the actuator experiment (Fig. 8)  -- skipped with --real-rig, where
#      the hardware bridge (already running, same ROS_DOMAIN_ID) replaces it;
# waits for the plant and the PRBS to finish, stops the recorder with SIGINT, then runs
#   scripts/ros2run mmam_ident identify --bag <out>/bag ... --plot <out>/plots
#       --write-params <out>/rig_identified.yaml --json
# and prints the identification JSON (also saved as <out>/identify.json) and where the bag,
# plots and parameter file are. Logs of every process are in <out>/logs/.
#
# Options:
#   --experiment actuator|base  (default actuator; identify_base.sh passes base)
#   --out DIR                   output folder (default output/identify_<experiment>)
#   --amplitude V               PRBS level (default 1 V actuator, 5 V base)
#   --bit-steps N               PRBS clock in 2 ms steps (default 1 actuator, 5 base)
#   --duration S                excitation length (default 8 s)
#   --linear                    switch the plant's non-linearities off
#   --lvdt-noise M              LVDT noise std [m] (plant parameter lvdt_noise_std)
#   --real-rig                  do not start the plant (a hardware bridge is running)
#   --record-all                also record mmam/lvdt, mmam/encoder and mmam/truth (default:
#                               only mmam/command and the experiment's sensor topic)
#   --domain N                  ROS_DOMAIN_ID to use (default: a free one in 215..232)
# Environment: MMAM_IDENT_WAIT_S bounds each wait for a process (default 300 s).
# Exit code: 0 on success, 2 for bad options, 1 if a step failed (its log is printed).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

experiment=actuator
out=""
amplitude=""
bit_steps=""
duration=8.0
linear=false
lvdt_noise=""
real_rig=false
record_all=false
domain=""
extra=()
die() { echo "error: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --experiment) [ $# -ge 2 ] || die "--experiment needs a value"; experiment="$2"; shift 2 ;;
        --out) [ $# -ge 2 ] || die "--out needs a value"; out="$2"; shift 2 ;;
        --amplitude) [ $# -ge 2 ] || die "--amplitude needs a value"; amplitude="$2"; shift 2 ;;
        --bit-steps) [ $# -ge 2 ] || die "--bit-steps needs a value"; bit_steps="$2"; shift 2 ;;
        --duration) [ $# -ge 2 ] || die "--duration needs a value"; duration="$2"; shift 2 ;;
        --linear) linear=true; shift ;;
        --lvdt-noise) [ $# -ge 2 ] || die "--lvdt-noise needs a value"; lvdt_noise="$2"; shift 2 ;;
        --real-rig) real_rig=true; shift ;;
        --record-all) record_all=true; shift ;;
        --domain) [ $# -ge 2 ] || die "--domain needs a value"; domain="$2"; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) die "unknown option $1 (see --help)" ;;
    esac
done
case "$experiment" in
    actuator) channel=coil; hold_base=true; trigger=lvdt; : "${amplitude:=1.0}"; : "${bit_steps:=1}" ;;
    base) channel=base; hold_base=false; trigger=encoder; : "${amplitude:=5.0}"; : "${bit_steps:=5}" ;;
    *) die "--experiment must be actuator or base, got '$experiment'" ;;
esac
[[ "$amplitude" =~ ^[0-9]*\.?[0-9]+([eE][-+]?[0-9]+)?$ ]] || die "--amplitude must be a positive number of volts, got '$amplitude'"
[[ "$bit_steps" =~ ^[1-9][0-9]*$ ]] || die "--bit-steps must be a positive integer, got '$bit_steps'"
[[ "$duration" =~ ^[0-9]*\.?[0-9]+$ ]] || die "--duration must be a positive number of seconds, got '$duration'"
if [ -n "$domain" ]; then
    [[ "$domain" =~ ^[0-9]+$ ]] && { [ "$domain" -le 101 ] || { [ "$domain" -ge 215 ] && [ "$domain" -le 232 ]; }; } \
        || die "--domain must be 0..101 or 215..232, got '$domain'"
fi
: "${out:=output/identify_$experiment}"

set +u  # the ROS/colcon setup files read unset variables
# shellcheck disable=SC1091
source scripts/env.sh
set -u
# An isolated domain, claimed with a lock for the whole run (scripts/lib/domain.sh). With
# --real-rig and --domain, the bridge's domain is used as given.
# shellcheck disable=SC1091
source "$ROOT/scripts/lib/domain.sh"
mmam_claim_domain "$domain" || exit 2
mkdir -p "$out/logs"
rm -rf "$out/bag" "$out/plots"
# ROS parameters are typed: pass doubles as doubles ("3" would be an integer).
duration=$(python -c "print(float('$duration'))")
amplitude=$(python -c "print(float('$amplitude'))")
stop_s=$(python -c "print(float('$duration') + 0.2)")

pids=()
cleanup() {
    for pid in "${pids[@]}"; do
        kill -INT "$pid" 2>/dev/null || true
    done
}
trap cleanup EXIT
# Wall-clock bound on each wait (safety against a hung graph, not for correctness).
wait_limit_s="${MMAM_IDENT_WAIT_S:-300}"
wait_bounded() {  # wait_bounded "PID LOG WHAT" ...: all must exit 0; the first failure stops the run
    local deadline=$((SECONDS + wait_limit_s)) entry pid log what left
    local -a pending=("$@")
    while [ "${#pending[@]}" -gt 0 ]; do
        left=()
        for entry in "${pending[@]}"; do
            read -r pid log what <<<"$entry"
            if kill -0 "$pid" 2>/dev/null; then
                left+=("$entry")
            else
                wait "$pid" || fail "$what failed" "$log"
            fi
        done
        pending=("${left[@]+"${left[@]}"}")
        [ "${#pending[@]}" -eq 0 ] && break
        if [ "$SECONDS" -ge "$deadline" ]; then
            read -r pid log what <<<"${pending[0]}"
            fail "$what did not finish within ${wait_limit_s} s" "$log"
        fi
        sleep 0.2
    done
}
fail() {
    echo "error: $1 (log: $2)" >&2
    tail -n 20 "$2" >&2 || true
    exit 1
}

# The recorder is not in the lockstep loop: on a loaded machine it can fall behind the graph
# and its reliable KEEP_LAST (depth 200) queues then drop samples (measured: 214 of 4000
# commands lost with four topics recorded while other jobs shared the 2 cores). Recording only
# the two topics identification reads halves its load; identify refuses a record with gaps.
if [ "$record_all" = true ]; then
    record_topics="mmam/command,mmam/lvdt,mmam/encoder,mmam/truth"
else
    record_topics="mmam/command,mmam/$trigger"
fi
echo "identify: experiment $experiment, ROS_DOMAIN_ID=$ROS_DOMAIN_ID, output in $out" >&2
scripts/ros2run mmam_bag recorder --ros-args -p output:="$out/bag" -p overwrite:=true \
    -p topics:="$record_topics" >"$out/logs/recorder.log" 2>&1 &
recorder_pid=$!
pids+=("$recorder_pid")

scripts/ros2run mmam_ident prbs --ros-args -p channel:="$channel" -p amplitude:="$amplitude" \
    -p bit_steps:="$bit_steps" -p duration_s:="$duration" -p trigger:="$trigger" \
    -p exit_on_done:=true -p wait_for_recorder:=true >"$out/logs/prbs.log" 2>&1 &
prbs_pid=$!
pids+=("$prbs_pid")

plant_pid=""
if [ "$real_rig" = false ]; then
    plant_args=(-p mode:=lockstep -p stop_after_s:="$stop_s" -p exit_on_stop:=true -p hold_base:="$hold_base")
    if [ "$linear" = true ]; then
        for name in saturation dead_zone friction backlash end_stops; do plant_args+=(-p "$name":=false); done
    fi
    [ -z "$lvdt_noise" ] || plant_args+=(-p lvdt_noise_std:="$lvdt_noise")
    scripts/ros2run mmam_plant_sim plant --ros-args "${plant_args[@]}" >"$out/logs/plant.log" 2>&1 &
    plant_pid=$!
    pids+=("$plant_pid")
    wait_bounded "$prbs_pid $out/logs/prbs.log the PRBS node" "$plant_pid $out/logs/plant.log the plant"
else
    wait_bounded "$prbs_pid $out/logs/prbs.log the PRBS node"
fi
kill -INT "$recorder_pid" 2>/dev/null || true
wait_bounded "$recorder_pid $out/logs/recorder.log the recorder"
pids=()

set +e
scripts/ros2run mmam_ident identify --bag "$out/bag" --experiment "$experiment" --model all \
    --duration "$duration" --plot "$out/plots" --write-params "$out/rig_identified.yaml" --json "${extra[@]}" \
    >"$out/identify.json" 2>"$out/logs/identify.log"
code=$?
set -e
if [ "$code" -ne 0 ]; then
    cat "$out/logs/identify.log" >&2
    if grep -q "misses .* samples on the grid" "$out/logs/identify.log"; then
        echo "hint: the recorder fell behind the lockstep graph and dropped samples (machine busy);" \
            "run again when it is quieter (a lockstep run is deterministic: same data)" >&2
    fi
    exit "$code"
fi
cat "$out/identify.json"
echo "bag:        $out/bag" >&2
echo "plots:      $out/plots" >&2
echo "parameters: $out/rig_identified.yaml" >&2
echo "json:       $out/identify.json" >&2
