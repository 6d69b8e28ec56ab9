"""Shape statistics of a maze: how corridor-like it is and how far its paths wind (how the
paper style was matched to the paper's mazes; ``roughnav maze stats`` prints them).

Local shape, over the free tiles:

- ``free_fraction``: free tiles over the interior (the border excluded);
- ``open_share``: all-free 2x2 blocks per free tile (each block counted once, at its top-left
  tile; rooms have many, corridors none);
- ``dead_end_share``, ``junction_share``, ``crossing_share``: the shares of free tiles with
  exactly one, three and four free 4-neighbours;
- ``cycles``: independent cycles of the free-tile graph (edges - nodes + 1; 0 for a tree).

Paths, over every unordered pair of distinct free tiles (shortest paths in 4-connected steps):

- ``mean_path``: the mean shortest-path length;
- ``far_share``: the share of pairs at least ``FAR`` steps apart;
- ``detour``: the mean of path length over Manhattan distance, over pairs whose Manhattan
  distance is at least ``DETOUR_MIN`` (how much a straight line underestimates a trip; NaN in
  a maze with no pair that far apart).

A set of mazes is summarised by the mean of each statistic over its mazes (``mean_stats``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from roughnav.errors import RoughnavError
from roughnav.maze.core import Maze

#: Pairs at least this many steps apart count as far (the paper's longest task distances).
FAR = 30
#: The detour averages over pairs at least this far apart in Manhattan distance.
DETOUR_MIN = 5


@dataclass(frozen=True)
class MazeStats:
    """The shape of one maze (or the mean over a set of mazes)."""

    free_fraction: float
    open_share: float
    dead_end_share: float
    junction_share: float
    crossing_share: float
    cycles: float
    mean_path: float
    far_share: float
    detour: float

    def to_dict(self) -> dict[str, float]:
        """Plain data."""
        return asdict(self)


def _edges(free: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both ends (tile indices) of every edge between two 4-adjacent free tiles."""
    down = free[:-1, :] & free[1:, :]
    right = free[:, :-1] & free[:, 1:]
    heads = np.concatenate([index[:-1, :][down], index[:, :-1][right]])
    tails = np.concatenate([index[1:, :][down], index[:, 1:][right]])
    return heads, tails


def maze_stats(maze: Maze) -> MazeStats:
    """Every statistic of one maze (see the module's docstring)."""
    free = ~np.asarray(maze.walls)
    cells = np.argwhere(free)
    nodes = len(cells)
    index = np.full(free.shape, -1)
    index[free] = np.arange(nodes)
    padded = np.pad(free, 1)
    neighbours = (
        padded[:-2, 1:-1].astype(int) + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
    )[free]
    block = free[:-1, :-1] & free[1:, :-1] & free[:-1, 1:] & free[1:, 1:]
    heads, tails = _edges(free, index)
    graph = coo_matrix((np.ones(len(heads)), (heads, tails)), shape=(nodes, nodes))
    upper = np.triu_indices(nodes, 1)
    path = shortest_path(graph, directed=False, unweighted=True)[upper]
    manhattan = np.abs(cells[:, None, :] - cells[None, :, :]).sum(-1)[upper]
    apart = manhattan >= DETOUR_MIN
    return MazeStats(
        free_fraction=float(free[1:-1, 1:-1].mean()),
        open_share=float(block.sum() / nodes),
        dead_end_share=float((neighbours == 1).mean()),
        junction_share=float((neighbours == 3).mean()),
        crossing_share=float((neighbours == 4).mean()),
        cycles=float(len(heads) - nodes + 1),
        mean_path=float(path.mean()),
        far_share=float((path >= FAR).mean()),
        detour=float((path[apart] / manhattan[apart]).mean()) if apart.any() else float("nan"),
    )


def mean_stats(mazes: list[Maze]) -> MazeStats:
    """The mean of each statistic over a set of mazes."""
    each = [maze_stats(m).to_dict() for m in mazes]
    return MazeStats(
        **{f.name: float(np.mean([s[f.name] for s in each])) for f in fields(MazeStats)}
    )


#: The paper's own mazes (DeepMind Lab corridor mazes), five a size, measured with
#: ``maze_stats`` from the maze files the authors ran (the files are not redistributed here).
#: ``roughnav maze stats`` prints them beside a generated set of the same size.
_PAPER_KEYS = (
    "crossing_share",
    "dead_end_share",
    "junction_share",
    "cycles",
    "mean_path",
    "far_share",
    "detour",
)
_PAPER_ROWS = {
    13: (0.003, 0.042, 0.172, 6, 11.3, 0.003, 1.48),
    17: (0.017, 0.036, 0.206, 15, 15.3, 0.049, 1.51),
    19: (0.021, 0.046, 0.269, 25, 20.5, 0.203, 1.82),
    21: (0.011, 0.040, 0.221, 23, 21.3, 0.239, 1.70),
}
PAPER_MAZE_STATS: dict[int, dict[str, float]] = {
    size: dict(zip(_PAPER_KEYS, row, strict=True)) for size, row in _PAPER_ROWS.items()
}

#: Shares are compared against at least this denominator: below 1% a share is a handful of
#: tiles or pairs in five mazes, and its relative difference says nothing.
SHARE_FLOOR = 0.01


def difference(value: float, reference: float, key: str) -> float:
    """The relative difference of a statistic from a reference (shares against at least
    ``SHARE_FLOOR``)."""
    scale = max(abs(reference), SHARE_FLOOR) if key.endswith("_share") else abs(reference)
    return (value - reference) / scale if scale else 0.0


#: How ``stats_rows`` prints each statistic: (column, format).
COLUMNS: dict[str, tuple[str, str]] = {
    "free_fraction": ("free", "{:.1%}"),
    "open_share": ("open 2x2", "{:.1%}"),
    "dead_end_share": ("dead ends", "{:.1%}"),
    "junction_share": ("3-way", "{:.1%}"),
    "crossing_share": ("4-way", "{:.1%}"),
    "cycles": ("cycles", "{:.1f}"),
    "mean_path": ("mean path", "{:.1f}"),
    "far_share": (f"pairs >= {FAR}", "{:.1%}"),
    "detour": ("detour", "{:.2f}"),
}


def stats_rows(sets: dict[str, list[Maze]]) -> list[dict[str, Any]]:
    """One row per named set of mazes (the mean of each statistic), each followed, where all
    its mazes have one size that ``PAPER_MAZE_STATS`` holds, by the paper's row and the
    largest relative difference from it."""
    rows: list[dict[str, Any]] = []
    for name, mazes in sets.items():
        if not mazes:
            raise RoughnavError(f"maze reference {name!r} names no mazes")
        mean = {k: None if v != v else v for k, v in mean_stats(mazes).to_dict().items()}
        row: dict[str, Any] = {"mazes": name, "count": len(mazes), **mean}
        sizes = {m.height for m in mazes} | {m.width for m in mazes}
        paper = PAPER_MAZE_STATS.get(next(iter(sizes))) if len(sizes) == 1 else None
        if paper:
            gaps = {k: difference(mean[k], v, k) for k, v in paper.items() if mean[k] is not None}
            worst = max(gaps, key=lambda k: abs(gaps[k]))
            row["largest_difference"] = {"statistic": worst, "relative": gaps[worst]}
        rows.append(row)
        if paper:
            rows.append({"mazes": f"the paper's {next(iter(sizes))}x{next(iter(sizes))}", **paper})
    return rows
