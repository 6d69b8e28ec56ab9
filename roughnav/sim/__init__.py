"""The pybullet world: maze mesh, textures, panorama rendering, its cache and physics."""

from roughnav.sim.cache import PanoramaCache, default_cache, panorama_key
from roughnav.sim.physics import MazePhysics, PhysicsSettings
from roughnav.sim.renderer import PanoramaRenderer, cell_centre, world_to_cell
from roughnav.sim.settings import RenderSettings

__all__ = [
    "MazePhysics",
    "PanoramaCache",
    "PanoramaRenderer",
    "PhysicsSettings",
    "RenderSettings",
    "cell_centre",
    "default_cache",
    "panorama_key",
    "world_to_cell",
]
