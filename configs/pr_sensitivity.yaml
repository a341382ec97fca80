# An ablation grid for pr-eval: extra XPRESS sensitivity rows (binarisation threshold, minimum cluster
# size, clutter threshold off = the paper's fixed threshold, the image variant of the polar histogram)
# beside the paper's Table III grid (the lists not named here keep the paper's values). Example:
#   xpress-slam pr-eval data/single_island --methods xpress,ringkey,referee --sweep-grid configs/pr_sensitivity.yaml
min_cluster_sizes_px: [1, 20, 60, 300]
binary_thresholds: [64, 192]
clutter_k: [0]
polar_histograms: [image]
