"""First-person panoramas of a maze, drawn by pybullet's CPU ("tiny") renderer.

Each renderer owns a DIRECT pybullet client that holds only the maze mesh: every body in a
client costs time per image even when out of view, so physics lives elsewhere.
"""

from __future__ import annotations

import math
import os

import numpy as np

from roughnav.maze.core import Cell, Maze
from roughnav.roughmap.directions import N_DIRECTIONS, YAWS_DEG
from roughnav.sim.mesh import build_maze_mesh
from roughnav.sim.quiet import connect_direct
from roughnav.sim.quiet import pybullet as p
from roughnav.sim.settings import RenderSettings, default_render_settings
from roughnav.sim.textures import texture_atlas


def cell_centre(maze: Maze, cell: Cell) -> tuple[float, float]:
    """World (x, y) of a tile centre, in tiles; row 0 is north."""
    r, c = cell
    return float(c) + 0.5, float(maze.height - r) - 0.5


def world_to_cell(maze: Maze, x: float, y: float) -> Cell:
    """The tile containing world point (x, y)."""
    return int(maze.height - 1 - math.floor(y)), int(math.floor(x))


class PanoramaRenderer:
    """Renders 8-view panoramas (E, NE, N, NW, W, SW, S, SE) anywhere in one maze."""

    def __init__(
        self,
        maze: Maze,
        settings: RenderSettings | None = None,
        cache_root: str | os.PathLike[str] | None = None,
    ) -> None:
        self.maze = maze
        self.settings = settings or default_render_settings()
        self._client = connect_direct()
        atlas = texture_atlas(self.settings.texture_px, cache_root)
        mesh = build_maze_mesh(maze, atlas, self.settings.wall_height, self.settings.wall_textures)
        shape = p.createVisualShape(
            p.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.indices.tolist(),
            uvs=mesh.uvs.tolist(),
            normals=mesh.normals.tolist(),
            physicsClientId=self._client,
        )
        body = p.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=self._client)
        texture = p.loadTexture(str(atlas.path), physicsClientId=self._client)
        p.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=self._client)
        s = self.settings
        self._projection = p.computeProjectionMatrixFOV(s.fov_deg, 1.0, s.near, s.far)

    def view(self, x: float, y: float, yaw_deg: float) -> np.ndarray:
        """One (res, res, 3) uint8 view from (x, y) at eye height, looking along yaw."""
        s = self.settings
        yaw = math.radians(yaw_deg) + s.yaw_offset_rad
        eye = [x + s.eye_offset, y + s.eye_offset, s.eye_height]
        target = [eye[0] + math.cos(yaw), eye[1] + math.sin(yaw), s.eye_height]
        view = p.computeViewMatrix(eye, target, [0.0, 0.0, 1.0])
        _, _, rgba, _, _ = p.getCameraImage(
            s.resolution,
            s.resolution,
            view,
            self._projection,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            lightDirection=s.light_direction,
            lightAmbientCoeff=s.light_ambient,
            lightDiffuseCoeff=s.light_diffuse,
            lightSpecularCoeff=0.0,
            shadow=0,
            physicsClientId=self._client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(s.resolution, s.resolution, 4)
        return rgba[:, :, :3].copy()

    def panorama(self, x: float, y: float) -> np.ndarray:
        """The (8, res, res, 3) uint8 panorama at world point (x, y)."""
        return np.stack([self.view(x, y, YAWS_DEG[i]) for i in range(N_DIRECTIONS)])

    def cell_panorama(self, cell: Cell) -> np.ndarray:
        """The panorama at the centre of a tile."""
        return self.panorama(*cell_centre(self.maze, cell))

    def all_cell_panoramas(self) -> np.ndarray:
        """(n_free, 8, res, res, 3): the panorama of every free cell, in free_cells order."""
        return np.stack([self.cell_panorama(tuple(cell)) for cell in self.maze.free_cells])

    def close(self) -> None:
        """Disconnect the pybullet client."""
        if self._client is not None and self._client >= 0:
            p.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> PanoramaRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
