#!/usr/bin/env bash
# Section 4 identification experiment, end to end: PRBS -> plant (or rig) -> bag -> identify.
#
#   scripts/identify_actuator.sh [options] [-- extra identify arguments]
#   scripts/identify_base.sh     [options]          (same script, --experiment base)
#
# Starts, as separate processes on an isolated ROS_DOMAIN_ID (mmam_experiments'
# ProcessGraph, the launcher run_graph.sh uses too):
#   1. the recorder   (mmam_bag recorder) -> <out>/bag
#   2. the PRBS node  (mmam_ident prbs), the lockstep command source
#   3. the plant sim  (mmam_plant_sim plant, mode lockstep, 8.2 s), with the slide held for
#      the actuator experiment (Fig. 8); it starts stepping once every endpoint of the three
#      has matched (the start-up handshake)  -- skipped with --real-rig, where the hardware
#      bridge (already running, same ROS_DOMAIN_ID) replaces it;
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
#   --mount slide|housing       actuator: slide held, beam free (default), or the housing on a
#                               fixed mount: Eq. 20's bench (docs/identification.md)
#   --real-rig                  do not start the plant (a hardware bridge is running)
#   --record-all                also record mmam/lvdt, mmam/encoder and mmam/truth (default:
#                               only mmam/command and the experiment's sensor topic)
#   --domain N                  ROS_DOMAIN_ID to use (default: a free one in 215..232)
# Environment: MMAM_IDENT_WAIT_S bounds each wait for a process (default 300 s).
# Exit code: 0 on success, 2 for bad options, 1 if a step failed (its log is printed).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_help "$0" "${1:-}"
mmam_env
mmam_tool mmam_experiments identify_experiment "$@"
