# Weather: the shared clutter front-end on, with its scan-to-scan correlation (docs/weather.md)
clutter_filter:
  enabled: true
  scan_correlation: true
