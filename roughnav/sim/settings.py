"""Render settings: every field that changes a pixel, hashed into the panorama cache key."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, fields
from typing import Any

#: Bump when rendering code changes pixels, so that stale cached panoramas are not reused.
RENDER_VERSION = 1
#: How wall faces are textured (``RenderSettings.wall_textures``).
WALL_TEXTURES = ("theme", "per-maze", "per-face")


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
    wall_textures: str = "theme"
    """'theme': one wall and one floor texture in every maze, as a DeepMind Lab level's theme
    (the default; the CVAE can then draw a landmark's view as it is); 'per-maze': one wall
    texture a maze, drawn from its texture seed; 'per-face': a texture drawn for every wall
    face (nearly unique views, unpredictable from a map; docs/findings.md)."""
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
    """Yaw offset that keeps mesh vertices off the camera plane (pybullet's tiny renderer drops
    triangles whose vertices lie on it)."""
    eye_offset: float = 1e-3
    """Eye offset in tiles, for the same bug."""

    def __post_init__(self) -> None:
        if not (8 <= self.resolution <= 512):
            raise ValueError(f"render resolution {self.resolution} is outside 8..512")
        if not (10.0 <= self.fov_deg <= 170.0):
            raise ValueError(f"render fov_deg {self.fov_deg} is outside 10..170")
        if self.wall_textures not in WALL_TEXTURES:
            raise ValueError(
                f"render wall_textures {self.wall_textures!r}: allowed are "
                + ", ".join(repr(w) for w in WALL_TEXTURES)
            )

    def digest(self) -> str:
        """A stable hash of these settings and the render code version."""
        payload = json.dumps({"v": RENDER_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()


_defaults: RenderSettings | None = None


def default_render_settings() -> RenderSettings:
    """The settings a renderer, cache or env uses when given none (``render_defaults``)."""
    return _defaults if _defaults is not None else RenderSettings()


def render_settings_from(changes: dict[str, Any] | None) -> RenderSettings:
    """RenderSettings with these fields changed; an unknown field is a ValueError naming it."""
    changes = dict(changes or {})
    known = {f.name for f in fields(RenderSettings)}
    unknown = sorted(set(changes) - known)
    if unknown:
        allowed = ", ".join(sorted(known))
        raise ValueError(f"render: unknown key {unknown[0]!r}; allowed are {allowed}")
    if "light_direction" in changes:
        changes["light_direction"] = tuple(changes["light_direction"])
    return RenderSettings(**changes)


@contextmanager
def render_defaults(settings: RenderSettings) -> Iterator[RenderSettings]:
    """Within the block, renderers, caches and envs given no settings use these (one unit's
    world, set by the pipeline worker around its stage; the CLI's --wall-textures)."""
    global _defaults
    before, _defaults = _defaults, settings
    try:
        yield settings
    finally:
        _defaults = before


def world_record() -> dict[str, Any]:
    """The world panoramas are drawn in now (``default_render_settings``), as plain data for a
    checkpoint trained on them."""
    return asdict(default_render_settings())


def check_world(recorded: dict[str, Any] | None, what: str) -> None:
    """Refuse what was trained on panoramas of another world than the one drawn now: a
    one-line RoughnavError naming the first differing field. None (a checkpoint written before
    worlds were recorded) is accepted."""
    from roughnav.errors import RoughnavError

    if recorded is None:
        return
    current = world_record()
    for name in sorted(set(current) & set(recorded)):
        then, now = recorded[name], current[name]
        if isinstance(now, tuple):
            then = tuple(then)
        if then != now:
            how = (
                f"roughnav --wall-textures {then} ..., or a study's render: key"
                if name == "wall_textures"
                else "a study's render: key"
            )
            raise RoughnavError(
                f"{what} was trained with render {name}={then!r}, but this run draws "
                f"{name}={now!r}; evaluate it in its own world ({how})"
            )
