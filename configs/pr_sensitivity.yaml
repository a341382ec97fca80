# pr-eval --sweep with extra XPRESS sensitivity rows (binarisation threshold, minimum cluster size,
# clutter threshold off = the paper's fixed threshold, the image variant of the polar histogram)
# beside the paper's Table III grid. Example:
#   xpress-slam pr-eval data/single_island --methods xpress,ringkey,referee --sweep \
#       --config configs/pr_sensitivity.yaml
place_recognition:
  evaluation:
    sweep_min_cluster_sizes_px: [1, 20, 60, 300]
    sweep_binary_thresholds: [64, 192]
    sweep_clutter_k: [0]
    sweep_polar_histograms: [image]
