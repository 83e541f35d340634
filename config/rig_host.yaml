# The host side of a real rig: parameters for the loop's nodes on the wall clock, on top of
# config/nodes.yaml (the nodes' defaults). Run them in one process (docs/benchmarks.md,
# "The wall-clock loop"):
#
#   scripts/ros2run mmam_experiments compose estimator controller bridge \
#       --ros-args --params-file config/nodes.yaml --params-file config/rig_host.yaml \
#       -p bridge:device_address:=<device IP>
#
# and the recorder in its own process. These are the values run_rig uses against the emulator
# (mmam_experiments.case.node_parameters(wall_clock=True)); test/test_config.py checks that.
estimator:
  ros__parameters:
    use_sim_time: false
    input_order: arrival        # fuse a camera frame when it comes, never hold the 2 ms path for it
    input_depth: 2              # qos.WALL_CLOCK_INPUT_DEPTH: shed a backlog, do not hold its lag
    max_ahead_periods: 50       # time_rule.WALL_CLOCK_MAX_AHEAD_PERIODS: a gap is lost samples
controller:
  ros__parameters:
    use_sim_time: false
    sync_mode: lockstep         # "per stamped step": answer each sample as its inputs come in
    input_depth: 2
    max_ahead_periods: 50
bridge:
  ros__parameters:
    use_sim_time: false
    input_depth: 2
