# Cheaper radar odometry: no phase correlation, fewer ICP iterations.
#   xpress-slam odometry DATA --config configs/odometry_fast.yaml
# Trade-off measured with this file on simulated single_island (seed 0): drift 3.08 % against the
# true poses instead of 2.05 % with the defaults.
odometry:
  translation_prior: constant_velocity
  max_num_iterations: 100
