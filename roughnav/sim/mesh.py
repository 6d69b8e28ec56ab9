"""The whole maze as one textured triangle mesh (pure geometry, no pybullet).

One mesh with a texture atlas renders about twice as fast as one body per wall.
Only wall faces that border a free cell are built, each facing into that cell, each with a
texture (one theme for every maze by default, or drawn from the maze's texture seed per maze
or per face); every free cell gets a floor quad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roughnav.maze.core import Maze
from roughnav.sim.textures import TextureAtlas


@dataclass(frozen=True)
class MeshArrays:
    """Vertices (n, 3), normals (n, 3), uvs (n, 2) and triangle indices (m,)."""

    vertices: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    indices: np.ndarray


def wall_faces(maze: Maze) -> list[tuple[int, int, str]]:
    """Every (row, col, side) where free cell (row, col) borders a wall on side N/S/W/E."""
    faces = []
    sides = (("N", -1, 0), ("S", 1, 0), ("W", 0, -1), ("E", 0, 1))
    for r, c in maze.free_cells:
        for side, dr, dc in sides:
            if not maze.is_free((r + dr, c + dc)):
                faces.append((int(r), int(c), side))
    return faces


def build_maze_mesh(
    maze: Maze, atlas: TextureAtlas, wall_height: float = 1.0, wall_textures: str = "theme"
) -> MeshArrays:
    """The maze mesh; textures as ``wall_textures`` says (RenderSettings), those drawn from
    maze.texture_seed in a fixed order."""
    rng = np.random.default_rng(maze.texture_seed)
    verts: list[list[float]] = []
    norms: list[list[float]] = []
    uvs: list[list[float]] = []
    idx: list[int] = []
    height = maze.height

    def quad(corners: list[list[float]], normal: list[float], slot: int) -> None:
        # corners: bottom-left, bottom-right, top-right, top-left, as seen from the front.
        # uv_rect is in image rows (top = 0); pybullet's v runs up from the image's bottom.
        u0, top, u1, bottom = atlas.uv_rect(slot)
        v_bottom, v_top = 1.0 - bottom, 1.0 - top
        base = len(verts)
        verts.extend(corners)
        norms.extend([normal] * 4)
        uvs.extend([[u0, v_bottom], [u1, v_bottom], [u1, v_top], [u0, v_top]])
        idx.extend([base, base + 1, base + 2, base, base + 2, base + 3])

    faces = wall_faces(maze)
    slots = rng.choice(np.asarray(atlas.wall_slots), size=len(faces))
    floor_slot = int(rng.choice(np.asarray(atlas.floor_slots)))
    if wall_textures == "theme":  # one look for every maze, as a DeepMind Lab theme
        slots = np.full(len(faces), atlas.wall_slots[0])
        floor_slot = atlas.floor_slots[0]
    elif wall_textures == "per-maze" and len(faces):
        slots = np.full(len(faces), slots[0])
    z = wall_height
    for (r, c, side), slot in zip(faces, slots, strict=True):
        x0, x1 = float(c), float(c + 1)
        y0, y1 = float(height - r - 1), float(height - r)
        if side == "N":  # wall at y = y1, seen looking north (+y): left is west.
            quad([[x0, y1, 0], [x1, y1, 0], [x1, y1, z], [x0, y1, z]], [0, -1, 0], int(slot))
        elif side == "S":  # wall at y = y0, seen looking south: left is east.
            quad([[x1, y0, 0], [x0, y0, 0], [x0, y0, z], [x1, y0, z]], [0, 1, 0], int(slot))
        elif side == "W":  # wall at x = x0, seen looking west: left is south.
            quad([[x0, y0, 0], [x0, y1, 0], [x0, y1, z], [x0, y0, z]], [1, 0, 0], int(slot))
        else:  # east wall at x = x1, seen looking east: left is north.
            quad([[x1, y1, 0], [x1, y0, 0], [x1, y0, z], [x1, y1, z]], [-1, 0, 0], int(slot))
    for r, c in maze.free_cells:
        x0, x1 = float(c), float(c + 1)
        y0, y1 = float(height - r - 1), float(height - r)
        quad([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], [0, 0, 1], floor_slot)
    return MeshArrays(
        vertices=np.asarray(verts, dtype=np.float64),
        normals=np.asarray(norms, dtype=np.float64),
        uvs=np.asarray(uvs, dtype=np.float64),
        indices=np.asarray(idx, dtype=np.int32),
    )
