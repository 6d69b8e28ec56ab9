"""A landmark generator that retrieves real views instead of decoding them (beyond
the paper).

``RetrievalGenerator`` imagines the panorama at a landmark by looking the landmark's rough-map
window up among the cells of other mazes (by default the CVAE's own data suite) and returning
the true panorama of a best-matching cell. It needs no training, sees only the rough map at
navigation time, and never retrieves a view of the maze being navigated (``excluding``).

Why it exists: with the true landmark views (``landmarks: truth``, an instrument) the improved
controller reaches 0.99 / 0.96 / 0.94 / 0.91 at d = 1 / 5 / 10 / 15 on unseen 13x13 mazes, with
the CVAE's views 0.97 / 0.79 / 0.43 / 0.31 (reports/closing-the-gap.md): the decoded images, not
the controller, lose the long routes. A retrieved view is a real image of a place with the same
local layout, which the controller reads as it reads its own observations.

Matching: the (2r+1) x (2r+1) window of the rough map around the cell (outside the grid counts
as occupied), a weighted Hamming distance with the centre 3x3 counted ``centre_weight`` times;
at ``temperature`` 0 a cell is drawn uniformly among the nearest, above 0 with probability
proportional to exp(-distance / temperature), so a retry may try a view of a layout a flip or
two away (map noise). Draws come from the episode's own generator, so batched and one-at-a-time
runs agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.maze.core import Cell, Maze
from roughnav.roughmap import OCCUPIED, RoughMap

#: The CVAE's data suite in the paper's style (roughnav.maze.suites): the default index.
DEFAULT_RETRIEVAL_MAZES: tuple[str, ...] = (
    "paper:5:0-9",
    "paper:7:0-9",
    "paper:9:0-9",
    "paper:11:0-9",
    "paper:13:0-9",
)


@dataclass(frozen=True)
class RetrievalConfig:
    """How a landmark's window is matched."""

    radius: int = 1
    """Window half-size: 1 = the paper's 3x3 patch, 2 = 5x5."""
    centre_weight: float = 4.0
    """Weight of the centre 3x3 cells in the distance when radius > 1."""
    temperature: float = 0.0
    """0: uniform among the nearest; > 0: exp(-distance / temperature) over every cell."""

    def __post_init__(self) -> None:
        if not 1 <= self.radius <= 4:
            raise RoughnavError(f"retrieval radius {self.radius} must be in 1..4")
        if self.centre_weight <= 0:
            raise RoughnavError(f"retrieval centre_weight {self.centre_weight} must be > 0")
        if self.temperature < 0:
            raise RoughnavError(f"retrieval temperature {self.temperature} must be >= 0")


def windows(roughmap: RoughMap, cells: np.ndarray, radius: int) -> np.ndarray:
    """(n, (2r+1)^2) uint8: the rough map's window around each cell (outside = occupied)."""
    padded = np.pad(roughmap.occupancy, radius, constant_values=OCCUPIED)
    size = 2 * radius + 1
    view = np.lib.stride_tricks.sliding_window_view(padded, (size, size))
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    return view[cells[:, 0], cells[:, 1]].reshape(len(cells), size * size)


class RetrievalGenerator:
    """Landmark panoramas retrieved from other mazes' cells by rough-map window."""

    takes_rng = True
    """The navigator hands ``landmark`` the episode's generator (seeded draws)."""

    def __init__(
        self,
        mazes: Sequence[Maze],
        panoramas: Sequence[np.ndarray],
        config: RetrievalConfig | None = None,
    ) -> None:
        self.config = config or RetrievalConfig()
        r = self.config.radius
        self.keys = np.concatenate(
            [windows(RoughMap.from_maze(m), m.free_cells, r) for m in mazes]
        ).astype(np.int16)
        self.views = np.concatenate(list(panoramas))
        self.owner = np.concatenate(
            [np.full(len(m.free_cells), i, dtype=np.int64) for i, m in enumerate(mazes)]
        )
        self.digests = [m.digest for m in mazes]
        weight = np.ones((2 * r + 1, 2 * r + 1))
        if r > 1:
            weight[r - 1 : r + 2, r - 1 : r + 2] = self.config.centre_weight
        self.weight = weight.ravel()
        self._allowed = np.ones(len(self.keys), dtype=bool)
        if len(self.views) != len(self.keys):
            raise RoughnavError("retrieval: one panorama per free cell of every maze is needed")

    def excluding(self, maze: Maze) -> RetrievalGenerator:
        """The same index without the cells of maze (the one being navigated)."""
        out = object.__new__(RetrievalGenerator)
        out.__dict__.update(self.__dict__)
        banned = [i for i, d in enumerate(self.digests) if d == maze.digest]
        out._allowed = ~np.isin(self.owner, banned)
        if not out._allowed.any():
            raise RoughnavError("retrieval: no maze is left once the navigated one is excluded")
        return out

    def distances(self, roughmap: RoughMap, cell: Cell) -> np.ndarray:
        """Weighted Hamming distance of every indexed cell's window to the landmark's."""
        query = windows(roughmap, np.array([cell]), self.config.radius)[0].astype(np.int16)
        return ((self.keys != query) * self.weight).sum(axis=1)

    def landmark(
        self, roughmap: RoughMap, cell: Cell, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The true panorama of a cell drawn among the best matches of the landmark's window."""
        rng = rng if rng is not None else np.random.default_rng([int(cell[0]), int(cell[1])])
        d = np.where(self._allowed, self.distances(roughmap, cell), np.inf)
        if self.config.temperature > 0:
            logits = -(d - d.min()) / self.config.temperature
            p = np.exp(logits)
            p /= p.sum()
            return self.views[rng.choice(len(p), p=p)]
        best = np.flatnonzero(d == d.min())
        return self.views[best[rng.integers(len(best))]]


def retrieval_generator(
    mazes: Sequence[Maze], config: RetrievalConfig | None = None
) -> RetrievalGenerator:
    """The retrieval index over mazes (their cached true panoramas)."""
    from roughnav.sim import default_cache

    cache = default_cache()
    return RetrievalGenerator(mazes, [cache.get(m) for m in mazes], config or RetrievalConfig())
