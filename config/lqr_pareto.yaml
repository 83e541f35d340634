# pareto_tune --sampler random --candidates 40 --cases 8 --generations 2 --confirm-cases 50 (--confirm-tolerance 0.15, the default): the pick
# g2c001 (median rms 0.0684 in, peak stroke 0.1408 in over the 50 cases). Run in two steps (docs/beyond_paper.md): the same
# search confirmed at 5 % (--out output/pareto_run/confirm5), then --screening output/pareto_run/confirm5/pareto.json
# --confirm-cases 50 --confirm-tolerance 0.15 (its 15 confirmed candidates reused, 9 more simulated).
# scripts/ros2run mmam_controller controller --ros-args --params-file THIS_FILE
controller:
  ros__parameters:
    mode: lqr_pareto
    weight_units: paper
    q1: 1.0
    q2: 0.5387984465742697
    q3: 0.6336247908316803
    q4: 1.1759785635019835
    r1: 4.511339929340996
    r2: 0.01632911620930722
