# SLAM on short, coarse sequences such as the simulator's small_loop (80 frames of 512 px, 6.5 m/px):
# the revisits come ~55 frames after the first pass, so a shorter recent window and denser keyframes;
# the ICP at 6.5 m/px is good to ~2 px, so only revisits estimated within 35 m become loops.
#   xpress-slam run data/small_loop --config configs/slam_small.yaml
backend:
  keyframes:
    every_frames: 2
  candidates:
    recent_window_frames: 30
  verification:
    max_loop_distance_m: 35.0
