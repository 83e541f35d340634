#!/usr/bin/env bash
# Run the whole MMAM graph as separate processes (no launch system), record it, stop it.
#
#   scripts/run_graph.sh --mode base|base_integral|mmam --out DIR [--duration S]
#                        [--impulse NS] [--strike-time S] [--domain ID] [--timeout S]
#                        [--rig-file F] [--seeds L,A,V] [--wall-clock] [--record-beam]
#                        [-- CONTROLLER_ROS_ARGS...]
#
# Starts recorder, estimator, controller, accelerometer, vision, beam_view, then the plant, each with
# scripts/ros2run and its own log in DIR/logs/; the plant waits until every endpoint of the
# graph has matched (the start-up handshake), steps in lockstep, strikes the tip at
# --strike-time and exits at --duration; then the others are stopped with SIGINT and each
# must exit cleanly within 2 s. The bag is DIR/bag; DIR/params.yaml holds every node's
# parameters. Anything after `--` is appended to the controller's --ros-args
# (e.g. -- -p q1:=2.0 -p r1:=10.0). The work is done by `mmam_experiments run_graph`.
# --record-beam: also record mmam/beam (the beam_view node's markers, docs/bags.md "Viewing").
#
# --wall-clock: the loop as against a rig: use_sim_time false everywhere, the plant in
# wall_clock mode (its own 2 ms steady timer), the controller answering each stamped step as
# it comes; prints the latency report (sample-to-command latency p50/p99/max, periods without
# their command, CPU share per process, recorder drops) beside the metrics
# (docs/benchmarks.md, "The graph").
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
mmam_env
mmam_tool mmam_experiments run_graph "$@"
