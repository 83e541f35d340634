# pareto_tune --candidates 40 --cases 8 --generations 2 --seed 0: the pick (median rms 0.0660 in, peak stroke 0.1603 in)
# scripts/ros2run mmam_controller controller --ros-args --params-file THIS_FILE
controller:
  ros__parameters:
    mode: lqr_pareto
    weight_units: paper
    q1: 1.0
    q2: 0.324245743050357
    q3: 0.8595264687959362
    q4: 3.408551861617238
    r1: 3.007166706522151
    r2: 0.012490985462542561
