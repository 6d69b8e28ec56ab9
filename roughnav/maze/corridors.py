"""Corridor mazes in the paper's style: a spanning tree on the odd lattice plus extra links.

The paper's mazes (DeepMind Lab's corridor mazes) differ from labmaze's default rooms joined
by corridors: about 61-64% of the interior free at every size, few open 2x2 blocks, 4-5% dead
ends, few 4-way crossings, a handful of loops that seldom cut a trip short, and long winding
trips (``roughnav.maze.stats``). This generator:

1. carves a spanning tree over the cells at odd coordinates with a growing-tree search: from
   the newest open cell with probability ``newest`` (a depth-first search when 1: long
   corridors), else from a random one, turning where it can with probability ``turn`` (no
   preference when ``None``);
2. knocks out ``links`` walls between two cells, in a seeded random order, keeping a link only
   where the two cells are ``loop_min``..``loop_max`` steps apart before it (a short loop
   barely shortens a trip, a long one cuts across the maze), beside a dead end with
   probability ``dead_end_p`` and where it would make a 4-way crossing with probability
   ``crossing_p``;
3. opens a Poisson number of spots (``spots`` per 100 lattice cells): a wall pillar and the
   two passages beside it, a small open area.

``PAPER_FIT`` holds the shape for each size of the paper's larger-mazes table (13, 17, 19,
21), found by a random search that minimised the largest relative difference from the paper's
statistics (``roughnav.maze.stats.PAPER_MAZE_STATS``) over seeds 0-4 and over seeds 5-34; any
other size takes the shape of the nearest fitted size (the larger on a tie) with its links
scaled by the lattice cells. Deterministic in (size, seed).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from roughnav.maze.core import Maze, check_size


@dataclass(frozen=True)
class CorridorShape:
    """The knobs of ``corridor_maze`` (see the module's docstring)."""

    links: int
    loop_min: int
    loop_max: int
    crossing_p: float
    dead_end_p: float
    spots: float
    newest: float = 1.0
    turn: float | None = None


#: The fitted shape at each size of the paper's larger-mazes table.
PAPER_FIT: dict[int, CorridorShape] = {
    13: CorridorShape(5, 8, 71, 0.0, 0.34, 1.46, 0.94, 0.115),
    17: CorridorShape(12, 3, 59, 0.47, 0.86, 1.9, 1.0, 0.8),
    19: CorridorShape(21, 2, 19, 0.19, 0.03, 1.9, 0.95, 0.18),
    21: CorridorShape(20, 5, 29, 0.0, 1.0, 2.0, 0.7, None),
}


def shape_for(size: int) -> CorridorShape:
    """The corridor shape of a size: ``PAPER_FIT``'s, or the nearest fitted size's with its
    links scaled by the lattice cells."""
    if size in PAPER_FIT:
        return PAPER_FIT[size]
    nearest = min(PAPER_FIT, key=lambda s: (abs(s - size), -s))
    cells = ((size - 1) // 2) ** 2 / ((nearest - 1) // 2) ** 2
    return replace(PAPER_FIT[nearest], links=round(PAPER_FIT[nearest].links * cells))


_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def _tree(walls: np.ndarray, n: int, shape: CorridorShape, rng: np.random.Generator) -> None:
    """Carve a spanning tree of the n x n lattice cells into ``walls`` (growing-tree search)."""
    visited = np.zeros((n, n), dtype=bool)
    start = (int(rng.integers(n)), int(rng.integers(n)))
    active = [start]
    heading: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    visited[start] = True
    walls[2 * start[0] + 1, 2 * start[1] + 1] = False
    while active:
        i = len(active) - 1 if rng.random() < shape.newest else int(rng.integers(len(active)))
        r, c = active[i]
        options = [
            (dr, dc)
            for dr, dc in _STEPS
            if 0 <= r + dr < n and 0 <= c + dc < n and not visited[r + dr, c + dc]
        ]
        if not options:
            active.pop(i)
            continue
        came = heading[(r, c)]
        if shape.turn is not None and came is not None and len(options) > 1:
            turns = [o for o in options if o != came]
            straight = [o for o in options if o == came]
            options = turns if (rng.random() < shape.turn and turns) or not straight else straight
        dr, dc = options[int(rng.integers(len(options)))]
        nr, nc = r + dr, c + dc
        visited[nr, nc] = True
        heading[(nr, nc)] = (dr, dc)
        walls[2 * nr + 1, 2 * nc + 1] = False
        walls[2 * r + 1 + dr, 2 * c + 1 + dc] = False  # the wall between the two cells
        active.append((nr, nc))


def _steps_between(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> int:
    """Shortest 4-connected path length from tile a to tile b over free tiles (breadth-first)."""
    seen = {a: 0}
    queue = deque([a])
    while queue:
        r, c = queue.popleft()
        for dr, dc in _STEPS:
            nxt = (r + dr, c + dc)
            if free[nxt] and nxt not in seen:
                if nxt == b:
                    return seen[(r, c)] + 1
                seen[nxt] = seen[(r, c)] + 1
                queue.append(nxt)
    return len(free.flat)  # unreachable: the tree spans every cell, so never here


def _degree(free: np.ndarray, tile: tuple[int, int]) -> int:
    """How many of a tile's four neighbours are free."""
    r, c = tile
    return int(free[r - 1, c]) + int(free[r + 1, c]) + int(free[r, c - 1]) + int(free[r, c + 1])


def _links(walls: np.ndarray, shape: CorridorShape, rng: np.random.Generator) -> None:
    """Knock out up to ``shape.links`` walls between two lattice cells (see the docstring)."""
    size = walls.shape[0]
    free = ~walls
    between = [
        (r, c)
        for r in range(1, size - 1)
        for c in range(1, size - 1)
        if (r % 2) != (c % 2) and walls[r, c]
    ]
    made = 0
    for i in rng.permutation(len(between)):
        if made >= shape.links:
            break
        r, c = between[i]
        ends = [(r - 1, c), (r + 1, c)] if r % 2 == 0 else [(r, c - 1), (r, c + 1)]
        degrees = [_degree(free, end) for end in ends]
        draws = rng.random(2)
        if 1 in degrees and draws[0] >= shape.dead_end_p:
            continue
        if 3 in degrees and draws[1] >= shape.crossing_p:
            continue
        if not shape.loop_min <= _steps_between(free, ends[0], ends[1]) <= shape.loop_max:
            continue
        walls[r, c] = False
        free[r, c] = True
        made += 1


def corridor_maze(size: int, seed: int, shape: CorridorShape | None = None) -> Maze:
    """A paper-style corridor maze of size x size tiles (border included); ``shape`` defaults to
    ``shape_for(size)``."""
    size = check_size(size)
    shape = shape or shape_for(size)
    rng = np.random.default_rng([size, int(seed), 0x5EED])
    walls = np.ones((size, size), dtype=bool)
    n = (size - 1) // 2  # lattice cells per side, at tiles 1, 3, ..., size - 2
    _tree(walls, n, shape, rng)
    _links(walls, shape, rng)
    # Open spots: a pillar (even, even) and the two passages between it and one diagonal cell.
    pillars = [(r, c) for r in range(2, size - 2, 2) for c in range(2, size - 2, 2)]
    spots = int(rng.poisson(shape.spots * n * n / 100)) if shape.spots else 0
    for i in rng.permutation(len(pillars))[:spots]:
        r, c = pillars[i]
        dr, dc = (int(v) for v in rng.choice([-1, 1], size=2))
        walls[r, c] = walls[r + dr, c] = walls[r, c + dc] = False
    return Maze(
        walls=walls,
        name=f"corridor-{size}-{seed}",
        texture_seed=size * 1_000_003 + int(seed) + 500_000,
        seed=int(seed),
    )
