# Weather with the odometry's motion gate: configs/weather.yaml, and a registration lost in clutter (yaw or
# translation far from the constant-velocity prediction) keeps the prediction instead (docs/weather.md
# section 4; not in configs/weather.yaml: on the clear complex_island it holds a wrong start)
clutter_filter:
  enabled: true
backend:
  verification:
    local_map_min_views: 2
    local_map_view_deg: 0.35
odometry:
  max_yaw_jump_deg: 5.0
  max_translation_jump_m: 20.0
  max_refused_frames: 12
