# Weather: the shared clutter front-end on, single-frame (docs/weather.md; configs/weather_scan.yaml adds
# the scan-to-scan correlation)
clutter_filter:
  enabled: true
