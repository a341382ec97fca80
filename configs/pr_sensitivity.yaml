# pr-eval --sweep with extra XPRESS sensitivity rows (binarisation threshold, minimum cluster size,
# clutter threshold off = the paper's fixed threshold, the image variant of the polar histogram)
# beside the paper's Table III grid. Example:
#   xpress-slam pr-eval data/single_island --methods xpress,ringkey,referee --sweep \
#       --config configs/pr_sensitivity.yaml
experiment:
  pr_sweep:
    min_cluster_sizes_px: [1, 20, 60, 300]
    binary_thresholds: [64, 192]
    clutter_k: [0]
    polar_histograms: [image]
