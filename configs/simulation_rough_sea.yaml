# Overrides for `xpress-slam simulate SCENARIO --config configs/simulation_rough_sea.yaml`:
# only the fields named here change; everything else keeps the preset's values.
clutter:
  sea_state: 5.0        # Douglas sea state: strong clutter far out from the ship
  rain_cells: 3
sensor:
  fluctuation: 0.9      # echoes fluctuate more from turn to turn
gps:
  dropouts_per_hour: 4.0
