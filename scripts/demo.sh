#!/usr/bin/env bash
# The main job: the disturbance-rejection experiment of the paper's Section 6 (Figs 18-20)
# through the node graph, one run per control mode, with plots and a summary table.
#
#   scripts/demo.sh [--duration S] [--impulse NS] [--ensemble N] [--out DIR]
#
# For each mode (base: Fig. 18, base_integral: Fig. 19, mmam: Fig. 20, with the paper's
# weights) it runs scripts/run_graph.sh: plant, accelerometer, vision, estimator, controller,
# beam_view and recorder as separate processes started with scripts/ros2run, the tip struck at
# 0.5 s, mmam/beam recorded too (open a bag in Foxglove or PlotJuggler: docs/bags.md);
# checks the recorded bag for completeness (bag_check) and analyses it
# (impulse_experiment --from-bag) into metrics and figures. Then, beyond the paper, the
# base_integral and mmam modes again with weights found by optimization
# (impulse_experiment --tune). Last, the ensemble: the five designs over a seeded family of
# N cases (default 50; strike time, impulse and friction +/-20 %, sensor seeds) on the node
# cores, whose bands and ratio bands the summary reports (docs/controller.md, "Results").
# Output: DIR/<run>/{bag,plots,logs,params.yaml,bag_check.json,metrics.json},
# DIR/ensemble/{bands.json,bands.md,results.json}, DIR/summary.md (default DIR: output/demo).
# Any failed step (a node exiting with an error or not stopping, an incomplete bag, a run
# whose controller watchdog tripped, a bag that cannot be analysed) stops the demo with
# "demo: ERROR: ..." and a non-zero exit.
set -Eeuo pipefail
current="set-up"; current_logs="the output above"
trap 'rc=$?; echo "demo: ERROR: ${current}: \"${BASH_COMMAND}\" failed with exit code ${rc} (see ${current_logs})" >&2; exit "$rc"' ERR
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
duration=5.0; impulse=0.05; ensemble_n=50; out="$ROOT/output/demo"
while [ $# -gt 0 ]; do
    case "$1" in
        --duration) duration="$2"; shift 2;;
        --impulse) impulse="$2"; shift 2;;
        --ensemble) ensemble_n="$2"; shift 2;;
        --out) out="$2"; shift 2;;
        *) echo "demo: error: unknown argument '$1' (use --duration, --impulse, --ensemble, --out)" >&2; exit 2;;
    esac
done
is_positive_number() { [[ "$1" =~ ^([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$ ]] && [[ ! "$1" =~ ^[0.]+([eE].*)?$ ]]; }
[[ "$ensemble_n" =~ ^[1-9][0-9]*$ ]] || { echo "demo: error: --ensemble must be a whole number >= 1, got '$ensemble_n'" >&2; exit 2; }
for pair in "duration:$duration" "impulse:$impulse"; do
    is_positive_number "${pair#*:}" || {
        echo "demo: error: --${pair%%:*} must be a positive number, got '${pair#*:}'" >&2; exit 2; }
done
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh

# The paper's weights (Eq. 33, 34), in the paper's units (weight_units: paper). The base
# modes clamp the proof mass and use only V_b, so the paper's R is r2 there.
declare -A weights=(
    [base]="-p q1:=1.0 -p q2:=0.0 -p q3:=1.0 -p q4:=0.0 -p r2:=1.0e-3"
    [base_integral]="-p q1:=1.0 -p q2:=0.0 -p q3:=1.0 -p q4:=0.1 -p r2:=1.0e-5"
    [mmam]="-p q1:=1.0 -p q2:=1.0 -p q3:=1.0 -p q4:=0.1 -p r1:=30.0 -p r2:=0.01"
)
declare -A figure=([base]="Fig. 18" [base_integral]="Fig. 19" [mmam]="Fig. 20")
mkdir -p "$out"
run_mode() { # run_mode RUN_NAME MODE WEIGHT_ARGS...
    local name="$1" mode="$2"; shift 2
    local run="$out/$name"
    current="run $name"; current_logs="$run/logs"
    rm -rf "$run"
    bash scripts/run_graph.sh --mode "$mode" --out "$run" --duration "$duration" --impulse "$impulse" --record-beam \
        -- "$@"
    # Every per-step topic must hold every step from step 0 (a lost message fails the demo).
    scripts/ros2run mmam_bag bag_check "$run/bag" --json >"$run/bag_check.json"
    scripts/ros2run mmam_experiments impulse_experiment --from-bag "$run/bag" --plot "$run/plots" --json \
        >"$run/metrics.json"
    echo "demo: $name metrics: $(cat "$run/metrics.json")"
    # A watchdog trip means the graph stalled and the commands were zeroed: not the experiment.
    python -c 'import json, sys
n = json.load(open(sys.argv[1]))["watchdog_steps"]
if n:
    sys.exit(f"demo: ERROR: run {sys.argv[2]}: the controller watchdog zeroed {n} steps (an input stalled); see {sys.argv[3]}/logs")' \
        "$run/metrics.json" "$name" "$run"
}
for mode in base base_integral mmam; do
    echo "demo: === $mode, the paper's weights (${figure[$mode]}) ==="
    # shellcheck disable=SC2086
    run_mode "$mode" "$mode" ${weights[$mode]}
done
# Beyond the paper: weights chosen by optimization (tuning.py: minimum rms end-point
# displacement with the stroke within 0.9 x 0.18 in and |V| <= 10 V, on the plant core),
# then run through the same node graph.
for mode in base_integral mmam; do
    echo "demo: === $mode, tuned weights ==="
    current="tuning $mode"; current_logs="the output above"
    mkdir -p "$out/${mode}_tuned"
    scripts/ros2run mmam_experiments impulse_experiment --mode "$mode" --tune --core --impulse "$impulse" \
        --duration "$duration" --json >"$out/${mode}_tuned.tuning.json"
    # A command substitution (not a process substitution) so that a failure stops the demo.
    tuned_args="$(python -c 'import json, sys
for k, v in json.load(open(sys.argv[1]))["weights"].items():
    print("-p"); print(f"{k}:={float(v)!r}")' "$out/${mode}_tuned.tuning.json")"
    mapfile -t tuned <<<"$tuned_args"
    [ "${#tuned[@]}" -ge 2 ] || { echo "demo: ERROR: tuning $mode gave no weights" >&2; exit 1; }
    echo "demo: tuned weights: ${tuned[*]}"
    run_mode "${mode}_tuned" "$mode" "${tuned[@]}"
    mv "$out/${mode}_tuned.tuning.json" "$out/${mode}_tuned/tuning.json"
done
echo "demo: === ensemble: the five designs over $ensemble_n cases (node cores, every core) ==="
current="ensemble"; current_logs="the output above"
mkdir -p "$out/ensemble"
scripts/ros2run mmam_experiments ensemble --n "$ensemble_n" --duration "$duration" \
    --variant base:base --variant base_integral:base_integral --variant mmam:mmam \
    --variant "base_integral_tuned:base_integral:$out/base_integral_tuned/tuning.json" \
    --variant "mmam_tuned:mmam:$out/mmam_tuned/tuning.json" \
    --ratio base_integral/mmam --ratio base_integral_tuned/mmam_tuned \
    --out "$out/ensemble" --markdown "$out/ensemble/bands.md" --json >"$out/ensemble/bands.json"
current="summary"; current_logs="the output above"
scripts/ros2run mmam_experiments demo_summary "$out" | tee "$out/summary.md"
echo "demo: done. Figures: $out/<mode>/plots/, bags: $out/<mode>/bag, summary: $out/summary.md"
