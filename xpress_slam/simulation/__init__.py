"""X-band marine radar simulator: a world, a route, the radar and GPS -> a MOANA-layout sequence.

>>> from xpress_slam.simulation import SCENARIOS, simulate, simulate_to_folder
>>> sim = simulate(SCENARIOS["single_island"], seed=0)      # in memory, frames rendered lazily
>>> frame = sim[0]                                           # a RadarFrame, heading-up
>>> simulate_to_folder("demo", "out/demo", seed=0)           # doctest: +SKIP
"""

from .config import (AnchorageSpec, CanalSpec, ClutterConfig, GpsConfig, IslandSpec, PierSpec, RouteConfig,
                     SensorConfig, SimulationConfig, WorldConfig)
from .export import simulate_to_folder, write_sequence
from .scenarios import ARCHIPELAGO, DEFAULT_SCENARIO, SCENARIOS, get_scenario
from .sensor import RadarSensor, footprints
from .simulator import SimulatedSequence, simulate
from .world import Targets

__all__ = [
    "ARCHIPELAGO", "AnchorageSpec", "CanalSpec", "ClutterConfig", "DEFAULT_SCENARIO", "GpsConfig", "IslandSpec",
    "PierSpec", "RadarSensor", "RouteConfig", "SCENARIOS", "SensorConfig", "SimulatedSequence", "SimulationConfig",
    "Targets", "WorldConfig", "footprints", "get_scenario", "simulate", "simulate_to_folder", "write_sequence",
]
