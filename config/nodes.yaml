# Default ROS parameters of the mmam nodes (ROS 2 params-file format).
#   scripts/ros2run mmam_plant_sim plant --ros-args --params-file config/nodes.yaml
# Each section repeats the defaults of the node's ParamSpec tuple (PLANT_PARAMS, ...): the
# tests check that they agree. Units are SI. Sections of other nodes are added below.
plant:
  ros__parameters:
    mode: lockstep              # lockstep | free_run | wall_clock (docs/interfaces.md)
    period_s: 0.002             # T [s]
    n_modes: 3
    clamp_proof_mass: false
    hold_base: false
    saturation: true
    dead_zone: true
    friction: true
    backlash: true
    end_stops: true
    rig_file: ""                # "" = config/rig.yaml
    lvdt_noise_std: 2.0e-06     # [m]
    encoder_counts_per_rev: 2000
    seed: 1
    stop_after_s: 0.0           # [s], 0 = run forever
    exit_on_stop: false
    lockstep_timeout_s: 1.0     # [s] steady time
    wait_truth_subscribers: 0   # multi-process runs: wait for this many mmam/truth subscribers
    wait_lvdt_subscribers: 0    # ... and mmam/lvdt subscribers before step 0
    strike_time_s: -1.0         # [s], < 0 = no scheduled strike
    strike_impulse_Ns: 0.05     # [N s]
    strike_duration_s: 0.002    # [s]

accelerometer:
  ros__parameters:
    noise_std: 0.05             # [m/s^2]
    bias: 0.0                   # [m/s^2]
    seed: 2
    decimation: 1

vision:
  ros__parameters:
    period_steps: 15            # N, T_v = N T
    period_s: 0.002             # [s]
    noise_std: 0.0005           # [m]
    latency_s: 0.0              # [s]
    dropout_probability: 0.0
    seed: 3
