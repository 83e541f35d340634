# pareto_tune --candidates 20 --cases 6 --seed 0: the pick (median rms 0.0667 in, peak stroke 0.1265 in)
# scripts/ros2run mmam_controller controller --ros-args --params-file THIS_FILE
controller:
  ros__parameters:
    mode: lqr_pareto
    weight_units: paper
    q1: 1.0
    q2: 0.00738303574272755
    q3: 0.21031818546148376
    q4: 3.436172211161799
    r1: 1.8104378486649009
    r2: 0.006158663797679849
