"""Plants: the simulated truth the controller acts on."""

from pin_dem.sim.plants.base import ConstrainedPlant, PlantOutput, no_disturbance
from pin_dem.sim.plants.dem_plant import DEMPlant
from pin_dem.sim.plants.sm_plant import SMPlant

__all__ = ["ConstrainedPlant", "DEMPlant", "PlantOutput", "SMPlant", "no_disturbance"]
