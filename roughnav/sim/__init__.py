"""The pybullet world: maze mesh, textures, panorama rendering, its cache and physics."""

from roughnav.sim.cache import PanoramaCache, default_cache, panorama_key
from roughnav.sim.physics import MazePhysics, PhysicsSettings
from roughnav.sim.renderer import PanoramaRenderer, cell_centre, world_to_cell
from roughnav.sim.settings import (
    WALL_TEXTURES,
    RenderSettings,
    check_world,
    default_render_settings,
    render_defaults,
    render_settings_from,
    world_record,
)

__all__ = [
    "MazePhysics",
    "PanoramaCache",
    "PanoramaRenderer",
    "PhysicsSettings",
    "RenderSettings",
    "WALL_TEXTURES",
    "cell_centre",
    "check_world",
    "default_cache",
    "default_render_settings",
    "panorama_key",
    "render_defaults",
    "render_settings_from",
    "world_record",
    "world_to_cell",
]
