# pr-eval --sweep with extra XPRESS sensitivity rows (binarisation threshold, minimum cluster size)
# beside the paper's Table III grid. Example:
#   xpress-slam pr-eval /work/cache/sim/single_island --methods xpress,ringkey,referee --sweep \
#       --config configs/pr_sensitivity.yaml
place_recognition:
  evaluation:
    sweep_min_cluster_sizes_px: [1, 4, 100]
    sweep_binary_thresholds: [64, 192]
