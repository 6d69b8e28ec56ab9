"""The rough 2-D map: a binary occupancy grid and the 3x3 local patch of every cell.

Convention: 1 = occupied (wall), 0 = free, as the paper states (its authors' code used
1 = free; docs/field-notes.md). Outside the grid counts as occupied.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from roughnav.maze.core import Cell, Maze

OCCUPIED = 1
FREE = 0


@dataclass(frozen=True, eq=False)
class RoughMap:
    """An immutable occupancy grid, uint8 with 1 = occupied."""

    occupancy: np.ndarray

    def __post_init__(self) -> None:
        grid = np.array(self.occupancy, dtype=np.uint8, copy=True)
        if grid.ndim != 2 or not np.isin(grid, (FREE, OCCUPIED)).all():
            raise ValueError("a rough map is a 2-D grid of 0 (free) and 1 (occupied)")
        grid.setflags(write=False)
        object.__setattr__(self, "occupancy", grid)

    @classmethod
    def from_maze(cls, maze: Maze) -> RoughMap:
        """The exact rough map of a maze."""
        return cls(maze.walls.astype(np.uint8))

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width)."""
        return self.occupancy.shape  # type: ignore[return-value]

    @cached_property
    def free_cells(self) -> np.ndarray:
        """Cells the map believes free, (n, 2) in row-major order."""
        return np.argwhere(self.occupancy == FREE).astype(np.int64)

    @cached_property
    def patches(self) -> np.ndarray:
        """(height, width, 3, 3) uint8: the 3x3 local patch centred on every cell."""
        padded = np.pad(self.occupancy, 1, constant_values=OCCUPIED)
        windows = np.lib.stride_tricks.sliding_window_view(padded, (3, 3))
        out = np.ascontiguousarray(windows)
        out.setflags(write=False)
        return out

    def patch(self, cell: Cell) -> np.ndarray:
        """The 3x3 local patch centred on cell (row-major, north row first)."""
        return self.patches[int(cell[0]), int(cell[1])]

    def is_free(self, cell: Cell) -> bool:
        """Whether the map shows cell as free (inside the grid)."""
        r, c = cell
        h, w = self.shape
        return 0 <= r < h and 0 <= c < w and self.occupancy[r, c] == FREE

    def to_text(self) -> str:
        """The map as text: '#' occupied, '.' free."""
        return "\n".join("".join("#" if v else "." for v in row) for row in self.occupancy)
