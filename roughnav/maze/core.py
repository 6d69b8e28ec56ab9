"""The maze record: a wall grid with its free cells and true shortest-path distances.

Coordinates: a cell is (row, col); row 0 is the north edge. In the 3-D world one tile is one
unit and the centre of tile (row, col) is x = col + 0.5, y = height - row - 0.5 (the authors'
DeepMind Lab convention of x = col*100+50, y = (size-row-1)*100+50, divided by 100;
docs/field-notes.md).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from roughnav.errors import RoughnavError

#: Maze sizes (borders included): odd, from MIN_SIZE to MAX_SIZE tiles.
MIN_SIZE = 5
MAX_SIZE = 21


def check_size(size: int) -> int:
    """Return size if it is an odd integer in MIN_SIZE..MAX_SIZE, else raise a one-line error."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise RoughnavError(f"maze size {size!r} is not an integer: use an odd size 5..21")
    if size < MIN_SIZE or size > MAX_SIZE or size % 2 == 0:
        raise RoughnavError(
            f"maze size {size} is invalid: use an odd size from {MIN_SIZE} to {MAX_SIZE}"
        )
    return int(size)


Cell = tuple[int, int]

#: The four grid moves, in action order: up (north), down (south), left (west), right (east).
ACTION_NAMES: tuple[str, ...] = ("up", "down", "left", "right")
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))

#: Distance value for pairs of cells with no path between them.
UNREACHABLE = -1


@dataclass(frozen=True, eq=False)
class Maze:
    """An immutable maze: ``walls[r, c]`` is True on a wall tile."""

    walls: np.ndarray
    name: str
    texture_seed: int = field(default=0)
    seed: int = field(default=-1)
    """The generator seed (labmaze); -1 for a maze read from a file."""

    def __post_init__(self) -> None:
        walls = np.array(self.walls, dtype=bool, copy=True)
        if walls.ndim != 2 or min(walls.shape) < 3:
            raise RoughnavError(f"maze {self.name!r}: the grid must be 2-D and at least 3x3")
        walls.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        if len(self.free_cells) < 2:
            raise RoughnavError(f"maze {self.name!r}: needs at least two free cells")
        _, n_components = ndimage.label(~walls)
        if n_components != 1:
            raise RoughnavError(
                f"maze {self.name!r}: free cells form {n_components} disconnected regions; "
                "a maze must be connected"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in tiles."""
        return self.walls.shape  # type: ignore[return-value]

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.walls.shape[0])

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.walls.shape[1])

    @cached_property
    def free_cells(self) -> np.ndarray:
        """Free cells as an (n, 2) int array of (row, col), in row-major order."""
        cells = np.argwhere(~self.walls).astype(np.int64)
        cells.setflags(write=False)
        return cells

    @cached_property
    def cell_index(self) -> np.ndarray:
        """(height, width) int array: the index of each free cell in free_cells, -1 on walls."""
        index = np.full(self.walls.shape, -1, dtype=np.int64)
        index[~self.walls] = np.arange(len(self.free_cells))
        index.setflags(write=False)
        return index

    @cached_property
    def digest(self) -> str:
        """A content hash of the wall grid (shape included)."""
        h = hashlib.sha256()
        h.update(np.asarray(self.walls.shape, dtype=np.int64).tobytes())
        h.update(np.packbits(self.walls).tobytes())
        return h.hexdigest()

    @cached_property
    def distances(self) -> np.ndarray:
        """True 4-connected shortest-path lengths in tiles between all free cells."""
        return shortest_path_lengths(self.walls, self.free_cells, self.cell_index)

    def is_free(self, cell: Cell) -> bool:
        """Whether cell lies inside the grid and is not a wall."""
        r, c = cell
        return 0 <= r < self.height and 0 <= c < self.width and not self.walls[r, c]

    def require_free(self, cell: Cell, what: str = "cell") -> Cell:
        """Return cell as a tuple, or raise a one-line error if it is a wall or off the grid."""
        r, c = int(cell[0]), int(cell[1])
        if not (0 <= r < self.height and 0 <= c < self.width):
            raise RoughnavError(
                f"{what} {r},{c} is outside maze {self.name!r} "
                f"(rows 0..{self.height - 1}, cols 0..{self.width - 1})"
            )
        if self.walls[r, c]:
            raise RoughnavError(f"{what} {r},{c} is a wall in maze {self.name!r}: pick a free cell")
        return (r, c)

    def index_of(self, cell: Cell) -> int:
        """Index of a free cell in free_cells."""
        return int(self.cell_index[self.require_free(cell)])

    def distance(self, a: Cell, b: Cell) -> int:
        """True shortest-path length in tiles between two free cells."""
        return int(self.distances[self.index_of(a), self.index_of(b)])

    def step(self, cell: Cell, action: int) -> Cell:
        """The cell reached by one grid move; a move into a wall stays in place."""
        dr, dc = MOVES[action]
        nxt = (cell[0] + dr, cell[1] + dc)
        return nxt if self.is_free(nxt) else (int(cell[0]), int(cell[1]))

    def to_text(self) -> str:
        """The maze as DeepMind Lab text: '*' wall, ' ' free."""
        return "\n".join("".join("*" if w else " " for w in row) for row in self.walls)


def grid_adjacency(free: np.ndarray, cell_index: np.ndarray) -> coo_matrix:
    """Sparse adjacency of free cells under 4-connected moves."""
    rows, cols = [], []
    h, w = free.shape
    for dr, dc in MOVES:
        src = np.argwhere(free)
        dst = src + (dr, dc)
        ok = (dst[:, 0] >= 0) & (dst[:, 0] < h) & (dst[:, 1] >= 0) & (dst[:, 1] < w)
        src, dst = src[ok], dst[ok]
        ok = free[dst[:, 0], dst[:, 1]]
        rows.append(cell_index[src[ok, 0], src[ok, 1]])
        cols.append(cell_index[dst[ok, 0], dst[ok, 1]])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    n = int(free.sum())
    return coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n))


def shortest_path_lengths(
    walls: np.ndarray, free_cells: np.ndarray, cell_index: np.ndarray
) -> np.ndarray:
    """All-pairs BFS distances (scipy.sparse.csgraph) as int32, UNREACHABLE where none."""
    graph = grid_adjacency(~walls, cell_index).tocsr()
    dist = shortest_path(graph, method="D", unweighted=True, directed=True)
    out = np.where(np.isfinite(dist), dist, UNREACHABLE).astype(np.int32)
    out.setflags(write=False)
    return out
