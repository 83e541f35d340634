# Default ROS parameters of the mmam nodes (ROS 2 params-file format).
#   scripts/ros2run mmam_plant_sim plant --ros-args --params-file config/nodes.yaml
# Each section repeats the defaults of the node's ParamSpec tuple (PLANT_PARAMS, ...):
# test/test_config.py checks that they agree. Units are SI. Command-line -p overrides win.
plant:
  ros__parameters:
    mode: lockstep              # lockstep | free_run | wall_clock (docs/interfaces.md)
    period_s: 0.002             # T [s]
    n_modes: 3
    clamp_proof_mass: false
    hold_base: false
    hold_housing: false         # actuator housing on a fixed mount (Eq. 20's bench)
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
    lockstep_timeout_s: 1.0     # [s] steady time; a stall this long is a WARN on /diagnostics
    stall_error_s: 5.0          # [s] steady time; a lockstep stall this long is an ERROR
    command_timeout_s: 0.1      # [s] wall_clock: no command this long -> zero applied
    wait_truth_subscribers: 0   # multi-process runs: wait for this many mmam/truth subscribers
    wait_lvdt_subscribers: 0    # ... and mmam/lvdt subscribers before step 0
    wait_for_nodes: ""          # comma-separated nodes whose endpoints must all match before step 0
    strike_time_s: -1.0         # [s], < 0 = no scheduled strike
    strike_impulse_Ns: 0.05     # [N s]
    strike_duration_s: 0.002    # [s]

accelerometer:
  ros__parameters:
    period_s: 0.002             # [s] plant period T (bound of the time rule)
    noise_std: 0.05             # [m/s^2]
    bias: 0.0                   # [m/s^2]
    seed: 2
    decimation: 1
    sampling: instantaneous     # instantaneous | period_mean (keeps impulsive velocity changes)

vision:
  ros__parameters:
    period_steps: 15            # N, T_v = N T
    period_s: 0.002             # [s]
    noise_std: 0.0005           # [m]
    latency_s: 0.0              # [s]
    dropout_probability: 0.0
    seed: 3

beam_view:
  ros__parameters:
    rate_hz: 30.0               # [Hz] drawings per second of stamp time, per source
    stations: 25                # points along the beam, clamp to tip
    lateral_scale: 10.0         # factor on every lateral coordinate drawn
    estimate_offset_m: 0.15     # [m] z of the estimate's drawing (truth at z = 0)
    n_modes: 3                  # beam modes of the view (>= the plant's n_modes)
    rig_file: ""                # "" = config/rig.yaml

estimator:
  ros__parameters:
    accel_noise_std: 0.05               # std of each accelerometer sample's error [m/s^2]
    vision_noise_std: 0.0005            # std of one vision sample's error [m]
    period_s: 0.002                     # nominal accelerometer period T [s]
    vision_every: 15                    # nominal N, T_v = N T
    gate_threshold: 16.0                # Mahalanobis gate on nu^2/S (chi-square, 1 dof)
    max_latency_s: 0.1                  # oldest vision exposure still fused retroactively [s]
    dropout_after_s: 0.1                # vision flagged overdue after this long without one [s]
    initial_position_std: 0.01          # std of the initial position [m]
    initial_velocity_std: 0.1           # std of the initial velocity [m/s]
    initialise_at_rest: true            # bumpless start: first vision sample sets y, y_dot = 0
    input_order: stamp                  # stamp (repeatable, simulation) | arrival (a real rig)
    input_depth: 200                    # accel subscription depth: 200 lockstep; 2 on the wall clock (sheds a backlog)
    max_ahead_periods: 5                # time rule bound: 5 lockstep; 50 on the wall clock
    vision_latency_s: 0.0               # nominal camera latency L [s] (= the vision node's latency_s)
    vision_wait_timeout_s: 0.2          # stamp order: longest wait for a due vision sample [s]

controller:
  ros__parameters:
    mode: mmam                          # base | base_integral | mmam (docs/controller.md)
    q1: 1.0                             # Eq. 33 weight on y [1/weight_units^2]
    q2: 1.0                             # Eq. 33 weight on Y - y (stroke) [1/weight_units^2]
    q3: 1.0                             # Eq. 33 weight on y_dot [1/weight_units^2]
    q4: 0.1                             # Eq. 34 weight on the integral of y [1/weight_units^2]
    r1: 30.0                            # Eq. 33 weight on V_m (coil) [1/V^2]
    r2: 0.01                            # Eq. 33 weight on V_b (base) [1/V^2]
    weight_units: paper                 # paper (in, in/s, in*s) | si (m, m/s, m*s)
    anti_windup: true                   # conditional integration of the integral state
    force_noise_std: 1.0                # observer: tip-force process noise per sample [N]
    estimate_position_std: 0.0002       # observer: noise of the estimated y [m]
    estimate_velocity_std: 0.005        # observer: noise of the estimated y_dot [m/s]
    lvdt_std: 2.0e-05                   # observer: LVDT noise [m]
    encoder_std: 2.0e-05                # observer: encoder noise at the slide [m]
    sync_mode: lockstep                 # lockstep (sim time, per stamped step) | wall_clock
    period_s: 0.002                     # control period T (design discretisation, wall-clock timer) [s]
    input_timeout_s: 0.25               # steady-clock watchdog timeout of the inputs [s]
    input_depth: 200                    # input subscriptions' depth: 200 lockstep; 2 on the wall clock
    max_ahead_periods: 5                # time rule bound: 5 lockstep; 50 on the wall clock
    rig_file: ""                        # rig parameter YAML (paper units)
    engage_position_std: 0.00025        # bumpless start: act once the estimate's position std <= this [m]
