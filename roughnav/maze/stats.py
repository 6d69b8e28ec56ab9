"""Shape statistics of a maze: how corridor-like it is (how the corridor style was matched to the
paper's).

- ``free_fraction``: free tiles over the interior (the border excluded);
- ``open_share``: all-free 2x2 blocks per free tile (each block counted once, at its top-left
  tile; rooms have many, corridors none);
- ``dead_end_share``: the share of free tiles with exactly one free 4-neighbour;
- ``cycles``: independent cycles of the free-tile graph (edges - nodes + 1; 0 for a tree).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from roughnav.maze.core import Maze


@dataclass(frozen=True)
class MazeStats:
    """The shape of one maze."""

    free_fraction: float
    open_share: float
    dead_end_share: float
    cycles: int

    def to_dict(self) -> dict[str, float]:
        """Plain data."""
        return asdict(self)


def maze_stats(maze: Maze) -> MazeStats:
    """Free fraction, open (2x2) share, dead-end share and cycle count of a maze."""
    free = ~np.asarray(maze.walls)
    interior = free[1:-1, 1:-1]
    block = free[:-1, :-1] & free[1:, :-1] & free[:-1, 1:] & free[1:, 1:]
    padded = np.pad(free, 1)
    neighbours = (
        padded[:-2, 1:-1].astype(int) + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
    )
    nodes = int(free.sum())
    edges = int((free[:-1, :] & free[1:, :]).sum() + (free[:, :-1] & free[:, 1:]).sum())
    return MazeStats(
        free_fraction=float(interior.mean()),
        open_share=float(block.sum() / nodes),
        dead_end_share=float((neighbours[free] == 1).mean()),
        cycles=edges - nodes + 1,
    )
