# The host side of a real rig in one node: the loop host (docs/architecture.md, "Two deployments
# of the same cores"). The sections of config/rig_host.yaml nested under the three parts, on top
# of config/nodes.yaml's defaults:
#
#   scripts/ros2run mmam_loop_host loop_host \
#       --ros-args --params-file config/loop_host.yaml -p bridge.device_address:=<device IP>
#
# and the recorder in its own process. The loop host's own parameters keep their defaults
# (mmam_loop_host.node_params). src/mmam_loop_host/test/test_config_loop_host.py checks that
# these are rig_host.yaml's values.
loop_host:
  ros__parameters:
    use_sim_time: false
    estimator:
      input_order: arrival        # fuse a camera frame when it comes, never hold the 2 ms path for it
      input_depth: 2
      max_ahead_periods: 50       # time_rule.WALL_CLOCK_MAX_AHEAD_PERIODS: a gap is lost samples
    controller:
      sync_mode: lockstep         # answer each stamped sample
      input_depth: 2
      max_ahead_periods: 50
    bridge:
      input_depth: 2
