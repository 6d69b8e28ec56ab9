"""The dynamic topological map (paper Section 4.3, Algorithm 1).

Nodes are the cells the rough map shows free, each with its 3x3 local patch. Directed edges
join 4-neighbours and start optimistic in both directions. Shortest paths use Dijkstra from
scipy.sparse.csgraph and the map proposes only the next landmark. A traversal that fails more
than ``max_failures`` times deletes its edge (the authors' code: more than 10 failures for
tiles, more than 3 for continuous control; docs/field-notes.md).

With ``wall_cost`` set (BEYOND THE PAPER), the cells the rough map shows as walls
(inside the border) are nodes too: entering one costs ``wall_cost`` instead of 1, so Dijkstra
tries a believed wall only where it saves more than that detour, or where the free cells have
no route left. A believed wall gets one try: an edge into one is deleted at its first failure.
A believed wall the robot stands on (a start, a goal, a reached landmark) becomes known free.
The paper's map (``wall_cost`` None) only ever deletes: a fake wall across the only corridor
of a corridor maze leaves no route at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from roughnav.maze.core import MOVES, Cell
from roughnav.roughmap import FREE, RoughMap

#: Authors' code defaults (docs/field-notes.md): edges go after more than this many failed
#: traversals.
TILE_MAX_FAILURES = 10
CONTINUOUS_MAX_FAILURES = 3


@dataclass(frozen=True)
class TopoMapExport:
    """A snapshot for figures: nodes, kept directed edges and deleted directed edges."""

    nodes: tuple[Cell, ...]
    edges: tuple[tuple[Cell, Cell], ...]
    deleted: tuple[tuple[Cell, Cell], ...]


def _move_of(a: Cell, b: Cell) -> int:
    return MOVES.index((b[0] - a[0], b[1] - a[1]))


class TopologicalMap:
    """Directed 4-neighbour graph over believed-free cells, with failure-driven deletions."""

    def __init__(
        self,
        roughmap: RoughMap,
        max_failures: int = TILE_MAX_FAILURES,
        wall_cost: float | None = None,
    ) -> None:
        self.roughmap = roughmap
        self.max_failures = int(max_failures)
        self.wall_cost = None if wall_cost is None else float(wall_cost)
        h, w = roughmap.shape
        free = roughmap.occupancy == FREE
        self._wall = np.zeros((h, w), dtype=bool)
        if self.wall_cost is not None:
            self._wall[1:-1, 1:-1] = ~free[1:-1, 1:-1]
        self._node = free | self._wall
        self._failures = np.zeros((h, w, len(MOVES)), dtype=np.int64)
        self._deleted = np.zeros((h, w, len(MOVES)), dtype=bool)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape."""
        return self.roughmap.shape

    def is_node(self, cell: Cell) -> bool:
        """Whether cell is a node."""
        r, c = cell
        h, w = self.shape
        return 0 <= r < h and 0 <= c < w and bool(self._node[r, c])

    def add_node(self, cell: Cell) -> None:
        """Make a cell a known-free node (the robot stands there, whatever the map says)."""
        self._node[cell] = True
        self._wall[cell] = False

    def believed_wall(self, cell: Cell) -> bool:
        """Whether cell is a node only because walls are tried (``wall_cost``), not seen free."""
        return bool(self._wall[cell])

    def patch(self, cell: Cell) -> np.ndarray:
        """The rough map's 3x3 local patch of a node."""
        return self.roughmap.patch(cell)

    def has_edge(self, a: Cell, b: Cell) -> bool:
        """Whether the directed edge a -> b exists."""
        return self.is_node(a) and self.is_node(b) and not self._deleted[a][_move_of(a, b)]

    def failures(self, a: Cell, b: Cell) -> int:
        """Failed traversals recorded on a -> b."""
        return int(self._failures[a][_move_of(a, b)])

    def record_failure(self, a: Cell, b: Cell) -> bool:
        """Count a failed traversal of a -> b; delete it past max_failures (at the first
        failure into a believed wall). True if deleted."""
        move = _move_of(a, b)
        self._failures[a][move] += 1
        limit = 0 if self._wall[b] else self.max_failures
        if self._failures[a][move] > limit:
            self._deleted[a][move] = True
            return True
        return False

    def delete_edge(self, a: Cell, b: Cell) -> None:
        """Delete a -> b now."""
        self._deleted[a][_move_of(a, b)] = True

    @property
    def n_deleted(self) -> int:
        """Number of deleted directed edges."""
        return int(self._deleted.sum())

    def _graph(self) -> tuple[csr_matrix, np.ndarray]:
        h, w = self.shape
        index = np.full((h, w), -1, dtype=np.int64)
        cells = np.argwhere(self._node)
        index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        rows, cols, costs = [], [], []
        for move, (dr, dc) in enumerate(MOVES):
            dst = cells + (dr, dc)
            ok = (dst[:, 0] >= 0) & (dst[:, 0] < h) & (dst[:, 1] >= 0) & (dst[:, 1] < w)
            src, dst = cells[ok], dst[ok]
            ok = self._node[dst[:, 0], dst[:, 1]] & ~self._deleted[src[:, 0], src[:, 1], move]
            src, dst = src[ok], dst[ok]
            rows.append(index[src[:, 0], src[:, 1]])
            cols.append(index[dst[:, 0], dst[:, 1]])
            wall = self._wall[dst[:, 0], dst[:, 1]]
            costs.append(np.where(wall, self.wall_cost or 1.0, 1.0))
        r, c = np.concatenate(rows), np.concatenate(cols)
        n = len(cells)
        return csr_matrix((np.concatenate(costs), (r, c)), shape=(n, n)), index

    def shortest_path(self, start: Cell, goal: Cell) -> list[Cell] | None:
        """Cells from start to goal along a shortest path (Dijkstra), or None if none exists."""
        if not (self.is_node(start) and self.is_node(goal)):
            return None
        graph, index = self._graph()
        cells = np.argwhere(self._node)
        s, g = index[start], index[goal]
        _, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
        if s != g and pred[g] < 0:
            return None
        path = [g]
        while path[-1] != s:
            path.append(pred[path[-1]])
        return [(int(cells[i][0]), int(cells[i][1])) for i in reversed(path)]

    def next_landmark(self, start: Cell, goal: Cell) -> Cell | None:
        """The next cell to reach on a shortest path, start itself at the goal, None if cut."""
        path = self.shortest_path(start, goal)
        if path is None:
            return None
        return path[1] if len(path) > 1 else path[0]

    def export(self) -> TopoMapExport:
        """Nodes, kept directed edges and deleted directed edges."""
        nodes = tuple((int(r), int(c)) for r, c in np.argwhere(self._node))
        kept, deleted = [], []
        for a in nodes:
            for dr, dc in MOVES:
                b = (a[0] + dr, a[1] + dc)
                if self.is_node(b):
                    (deleted if self._deleted[a][_move_of(a, b)] else kept).append((a, b))
        return TopoMapExport(nodes=nodes, edges=tuple(kept), deleted=tuple(deleted))
