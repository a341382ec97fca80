# Weather: the shared clutter front-end on, single-frame (docs/weather.md; configs/weather_scan.yaml adds
# the scan-to-scan correlation)
clutter_filter:
  enabled: true
# Loop verification on the points that persist from turn to turn (docs/weather.md, section 4): the sea
# spikes the front-end leaves live about a second, less than a turn, so each is in one frame of a keyframe's
# local map, matches nothing in the other pass and held the overlap of true loops in a rough sea under the
# gate (loop recall 5 % on the held-out seed); land and moored vessels are seen in every frame. The radius
# grows by an azimuth bin of the point extraction with range, so a far coast persists too.
backend:
  verification:
    local_map_min_views: 2
    local_map_view_deg: 0.35
