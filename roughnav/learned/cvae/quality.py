"""Generator quality: held-out reconstruction error and patch fidelity .

Patch fidelity: generate the panorama of every cell of a held-out maze from its 3x3 patch; it
counts when its nearest true panorama (L2) among all cells of that maze has the same patch.
Chance: the probability that a uniformly random cell of the maze shares the patch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from roughnav.maze import Maze
from roughnav.roughmap import RoughMap
from roughnav.sim import default_cache


def patch_fidelity(
    panorama_of: Callable[[np.ndarray], np.ndarray], mazes: Sequence[Maze]
) -> dict[str, float]:
    """Fidelity of a patch -> panorama function on the mazes, with the chance rate."""
    hits, chance, exact, n = 0.0, 0.0, 0.0, 0
    for maze in mazes:
        true = default_cache().get(maze).reshape(len(maze.free_cells), -1).astype(np.float32)
        rough = RoughMap.from_maze(maze)
        cells = maze.free_cells
        patches = rough.patches[cells[:, 0], cells[:, 1]].reshape(len(cells), 9)
        generated = np.stack([panorama_of(p.reshape(3, 3)) for p in patches])
        gen = generated.reshape(len(cells), -1).astype(np.float32)
        d2 = (true**2).sum(1)[None, :] - 2.0 * gen @ true.T
        nearest = d2.argmin(axis=1)
        same = (patches[nearest] == patches).all(axis=1)
        share = (patches[:, None, :] == patches[None, :, :]).all(axis=2).mean(axis=1)
        hits += same.sum()
        chance += share.sum()
        exact += (nearest == np.arange(len(cells))).sum()
        n += len(cells)
    return {"patch_fidelity": hits / n, "chance": chance / n, "exact_cell": exact / n}
