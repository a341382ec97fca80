# Accept verified loops whatever the distance between the two passes (the default takes only
# revisits within 40 m). The ICP recovers relative poses hundreds of metres apart on the simulated
# island routes (loops.csv: true_error_m), but such loops count as "false" by the 50 m criterion.
#   xpress-slam run data/single_island --config configs/slam_far_loops.yaml
backend:
  verification:
    max_loop_distance_m: 1000.0
