"""Render settings: every field that changes a pixel, hashed into the panorama cache key."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

#: Bump when rendering code changes pixels, so that stale cached panoramas are not reused.
RENDER_VERSION = 1


@dataclass(frozen=True)
class RenderSettings:
    """How a panorama is drawn."""

    resolution: int = 32
    """Width and height of each of the 8 views, in pixels (the paper: 32)."""
    fov_deg: float = 90.0
    """Horizontal and vertical field of view of each view."""
    eye_height: float = 0.5
    """Camera height in tiles (walls are wall_height tall)."""
    wall_height: float = 1.0
    """Wall height in tiles."""
    texture_px: int = 32
    """Side of each texture in the atlas, in pixels."""
    near: float = 0.01
    """Near clipping plane, in tiles."""
    far: float = 40.0
    """Far clipping plane, in tiles."""
    light_direction: tuple[float, float, float] = (0.4, 0.7, 1.0)
    """Direction towards the light; walls facing it are brighter, like DeepMind Lab's shading."""
    light_ambient: float = 0.65
    """Ambient light coefficient: faces turned from the light still show their texture."""
    light_diffuse: float = 0.45
    """Diffuse light coefficient."""
    yaw_offset_rad: float = 1e-3
    """Yaw offset that keeps mesh vertices off the camera plane (the renderer bug in NOTES 3)."""
    eye_offset: float = 1e-3
    """Eye offset in tiles, for the same bug."""

    def __post_init__(self) -> None:
        if not (8 <= self.resolution <= 512):
            raise ValueError(f"render resolution {self.resolution} is outside 8..512")
        if not (10.0 <= self.fov_deg <= 170.0):
            raise ValueError(f"render fov_deg {self.fov_deg} is outside 10..170")

    def digest(self) -> str:
        """A stable hash of these settings and the render code version."""
        payload = json.dumps({"v": RENDER_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()
