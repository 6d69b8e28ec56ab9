"""What the envs share: building the maze, and choosing start and goal at reset."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.maze import Cell, Maze, generate_maze, read_dmlab


def resolve_maze(
    maze: Maze | None = None,
    size: int | None = None,
    maze_seed: int = 0,
    maze_file: str | os.PathLike[str] | None = None,
) -> Maze:
    """The env's maze: given directly, read from a DeepMind Lab file, or generated."""
    if maze is not None:
        return maze
    if maze_file is not None:
        return read_dmlab(maze_file)
    return generate_maze(13 if size is None else size, maze_seed)


def _as_cell(value: Any, what: str) -> Cell:
    try:
        r, c = value
        return int(r), int(c)
    except (TypeError, ValueError):
        raise RoughnavError(f"{what} {value!r} is not a (row, col) pair") from None


def choose_start_goal(
    maze: Maze, options: Mapping[str, Any] | None, rng: np.random.Generator
) -> tuple[Cell, Cell]:
    """Start and goal from reset options ('start', 'goal'), sampling whatever is missing."""
    options = options or {}
    free = maze.free_cells
    if options.get("start") is not None:
        start = maze.require_free(_as_cell(options["start"], "start"), "start")
    else:
        start = tuple(int(v) for v in free[rng.integers(len(free))])
    if options.get("goal") is not None:
        goal = maze.require_free(_as_cell(options["goal"], "goal"), "goal")
    else:
        others = np.flatnonzero(maze.cell_index[free[:, 0], free[:, 1]] != maze.index_of(start))
        goal = tuple(int(v) for v in free[others[rng.integers(len(others))]])
    return start, goal  # type: ignore[return-value]


def panorama_to_channels(panorama: np.ndarray) -> np.ndarray:
    """(..., 8, H, W, 3) views to (..., 24, H, W) channel-first, the layout SB3 sees as an image."""
    *lead, v, h, w, c = panorama.shape
    moved = np.moveaxis(panorama, -1, -3)  # (..., 8, 3, H, W)
    return np.ascontiguousarray(moved).reshape(*lead, v * c, h, w)


def channels_to_panorama(channels: np.ndarray) -> np.ndarray:
    """Inverse of panorama_to_channels."""
    *lead, vc, h, w = channels.shape
    views = channels.reshape(*lead, vc // 3, 3, h, w)
    return np.ascontiguousarray(np.moveaxis(views, -3, -1))
