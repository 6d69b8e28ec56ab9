"""Corridor mazes in the paper's style: a perfect maze on the odd lattice plus extra links.

The paper's mazes (DeepMind Lab's corridor mazes) differ from labmaze's default rooms joined
by corridors: about 61-64% of the interior free at every size, few open 2x2
blocks, 4-6% dead ends, and a handful of loops. This generator carves a perfect maze with a
randomized depth-first search over the cells at odd coordinates, then knocks out
``extra_links`` of the walls between two cells (each adds a loop) and opens ``open_spots``
wall pillars together with two passages beside them (each makes a small open area).
Deterministic in (size, seed).
"""

from __future__ import annotations

import numpy as np

from roughnav.maze.core import Maze, check_size

#: Extra links: 0.2 per lattice cell less 3 (so loops grow with size, as they do in the
#: paper's mazes); open spots per 100 lattice cells. tests/test_maze.py checks the result.
EXTRA_LINKS_PER_CELL = 0.2
EXTRA_LINKS_OFFSET = 3
OPEN_SPOTS_PER_100_CELLS = 3.0


def corridor_maze(size: int, seed: int) -> Maze:
    """A paper-style corridor maze of size x size tiles (border included)."""
    size = check_size(size)
    rng = np.random.default_rng([size, int(seed), 0x5EED])
    walls = np.ones((size, size), dtype=bool)
    n = (size - 1) // 2  # lattice cells per side, at tiles 1, 3, ..., size - 2
    visited = np.zeros((n, n), dtype=bool)
    start = (int(rng.integers(n)), int(rng.integers(n)))
    stack = [start]
    visited[start] = True
    walls[2 * start[0] + 1, 2 * start[1] + 1] = False
    steps = ((-1, 0), (1, 0), (0, -1), (0, 1))
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc)
            for dr, dc in steps
            if 0 <= r + dr < n and 0 <= c + dc < n and not visited[r + dr, c + dc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        visited[nr, nc] = True
        walls[2 * nr + 1, 2 * nc + 1] = False
        walls[r + nr + 1, c + nc + 1] = False  # the wall between the two cells
        stack.append((nr, nc))
    # Extra links: walls between two lattice cells (one odd and one even coordinate), never
    # beside a dead end, so the dead ends of the perfect maze stay.
    free = (~walls).astype(int)
    dead = {
        (r, c)
        for r in range(1, size - 1, 2)
        for c in range(1, size - 1, 2)
        if free[r - 1, c] + free[r + 1, c] + free[r, c - 1] + free[r, c + 1] == 1
    }
    between = [
        (r, c)
        for r in range(1, size - 1)
        for c in range(1, size - 1)
        if (r % 2) != (c % 2)
        and walls[r, c]
        and not ({(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)} & dead)
    ]
    links = max(0, int(round(EXTRA_LINKS_PER_CELL * n * n)) - EXTRA_LINKS_OFFSET)
    for i in rng.permutation(len(between))[:links]:
        walls[between[i]] = False
    # Open spots: a pillar (even, even) and the two passages between it and one diagonal cell.
    pillars = [(r, c) for r in range(2, size - 2, 2) for c in range(2, size - 2, 2)]
    spots = max(1, int(round(OPEN_SPOTS_PER_100_CELLS * n * n / 100)))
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
