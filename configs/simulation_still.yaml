# Overrides for `xpress-slam simulate SCENARIO --config configs/simulation_still.yaml`:
# every turn rendered from the ship's pose at the frame's stamp, an undistorted image that no real radar
# gives (by default each spoke is rendered from the pose the antenna sweeps it from, and the ship moves
# 15-20 m during one turn). For measuring what the antenna's turn costs; see docs/intra_scan_motion.md.
sensor:
  intra_scan_motion: false
