# Weather: the shared clutter front-end on, single-frame (docs/weather.md; configs/weather_scan.yaml adds
# the scan-to-scan correlation)
clutter_filter:
  enabled: true
# A registration lost in clutter (yaw or translation far from the constant-velocity prediction) keeps the
# prediction instead (docs/weather.md section 4)
odometry:
  max_yaw_jump_deg: 5.0
  max_translation_jump_m: 20.0
  max_refused_frames: 12
