"""Appendix C's figure: ground-truth panoramas beside generated ones for the same patch."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from roughnav.maze import Maze
from roughnav.report.plotting import save_figure
from roughnav.roughmap import DIRECTIONS, RoughMap
from roughnav.sim import default_cache


def generation_figure(
    maze: Maze,
    cells: Sequence[tuple[int, int]],
    panorama_of: Callable[[np.ndarray], np.ndarray],
    path: str | os.PathLike[str],
    title: str = "ground truth (left), local map (centre), generated (right)",
) -> Path:
    """One row per cell: its 8 true views, its 3x3 patch, the 8 generated views."""
    rough = RoughMap.from_maze(maze)
    panoramas = default_cache().get(maze)
    fig, axes = plt.subplots(len(cells), 17, figsize=(17, 1.15 * len(cells) + 0.6))
    axes = np.atleast_2d(axes)
    for row, cell in enumerate(cells):
        true = panoramas[maze.cell_index[cell]]
        patch = rough.patch(cell)
        generated = panorama_of(patch)
        for d in range(8):
            axes[row, d].imshow(true[d], interpolation="nearest")
            axes[row, 9 + d].imshow(generated[d], interpolation="nearest")
            if row == 0:
                axes[row, d].set_title(DIRECTIONS[d], fontsize=8)
                axes[row, 9 + d].set_title(DIRECTIONS[d], fontsize=8)
        axes[row, 8].imshow(1 - patch, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        axes[row, 8].set_title(f"{cell[0]},{cell[1]}", fontsize=7)
        for ax in axes[row]:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{maze.name}: {title}")
    return save_figure(fig, path)
