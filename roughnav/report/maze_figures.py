"""Figures of one maze: the true maze, its rough map and the panorama at a cell."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from roughnav.maze import Cell, Maze
from roughnav.report.plotting import save_figure
from roughnav.roughmap import DIRECTIONS, RoughMap


def rough_map_codes(maze: Maze, roughmap: RoughMap) -> np.ndarray:
    """0 free, 1 wall, 2 fake corridor (wall shown free), 3 fake wall (free shown as wall)."""
    walls = maze.walls
    occ = roughmap.occupancy.astype(bool)
    codes = np.where(occ, 1, 0)
    codes[walls & ~occ] = 2
    codes[~walls & occ] = 3
    return codes


def maze_overview_figure(
    maze: Maze,
    roughmap: RoughMap,
    cell: Cell,
    panorama: np.ndarray,
    path: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """A PNG of the true maze, the rough map (errors coloured) and the 8 views at cell."""
    fig = plt.figure(figsize=(12, 5.2))
    grid = fig.add_gridspec(2, 8, height_ratios=[3.2, 1.0], hspace=0.25)
    ax_maze = fig.add_subplot(grid[0, 0:4])
    ax_map = fig.add_subplot(grid[0, 4:8])
    ax_maze.imshow(maze.walls, cmap=ListedColormap(["#f2e6b3", "#3b6e3b"]), vmin=0, vmax=1)
    ax_maze.set_title("true maze (3-D world layout)")
    codes = rough_map_codes(maze, roughmap)
    cmap = ListedColormap(["#ffffff", "#222222", "#e07b39", "#3977e0"])
    ax_map.imshow(codes, cmap=cmap, vmin=0, vmax=3)
    n_fake_corr = int((codes == 2).sum())
    n_fake_wall = int((codes == 3).sum())
    ax_map.set_title(
        f"rough 2-D map (orange: {n_fake_corr} fake corridors, blue: {n_fake_wall} fake walls)"
    )
    for ax in (ax_maze, ax_map):
        ax.plot(cell[1], cell[0], marker="o", color="red", markersize=8)
        ax.set_xticks(range(0, maze.width, 2))
        ax.set_yticks(range(0, maze.height, 2))
    for i, name in enumerate(DIRECTIONS):
        ax = fig.add_subplot(grid[1, i])
        ax.imshow(panorama[i], interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    fig.suptitle(title or f"{maze.name}: panorama at cell {cell[0]},{cell[1]}")
    return save_figure(fig, path)
