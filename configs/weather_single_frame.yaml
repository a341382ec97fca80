# Weather: the shared clutter front-end on, single-frame only (no scan-to-scan correlation; docs/weather.md)
clutter_filter:
  enabled: true
  scan_correlation: false
