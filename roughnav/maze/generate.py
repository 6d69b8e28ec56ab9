"""Mazes from labmaze, DeepMind Lab's own random maze generator."""

from __future__ import annotations

import labmaze
import numpy as np

from roughnav.errors import RoughnavError
from roughnav.maze.core import Maze, check_size
from roughnav.maze.corridors import corridor_maze

#: Maze styles: labmaze's default rooms-and-corridors, or the paper's corridor mazes.
STYLES = ("labmaze", "paper")


def generate_maze(size: int, seed: int) -> Maze:
    """A labmaze maze of size x size tiles (border included), deterministic in (size, seed).

    labmaze's defaults are kept (up to 4 rooms joined by 1-tile corridors); its spawn and goal
    tokens are ignored, since tasks draw starts and goals themselves.
    """
    size = check_size(size)
    if int(seed) < 0:
        raise RoughnavError(f"maze seed {seed} is invalid: use a non-negative integer")
    generated = labmaze.RandomMaze(height=size, width=size, random_seed=int(seed))
    layer = np.asarray(generated.entity_layer)
    walls = layer == "*"
    # labmaze quirk: at size 5 most seeds leave part of the border open. A DeepMind Lab maze
    # is enclosed, so the border is closed here (it changes nothing at sizes >= 7).
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    # labmaze mazes come with their border; a texture seed of (size, seed) keeps two sizes
    # with the same seed from sharing wall textures.
    return Maze(
        walls=walls,
        name=f"labmaze-{size}-{seed}",
        texture_seed=size * 1_000_003 + seed,
        seed=int(seed),
    )


def make_maze(size: int, seed: int, style: str = "labmaze") -> Maze:
    """A generated maze of a style: ``labmaze`` (``generate_maze``) or ``paper``
    (``roughnav.maze.corridors.corridor_maze``)."""
    if style == "labmaze":
        return generate_maze(size, seed)
    if style == "paper":
        if int(seed) < 0:
            raise RoughnavError(f"maze seed {seed} is invalid: use a non-negative integer")
        return corridor_maze(size, seed)
    raise RoughnavError(f"maze style {style!r} is unknown: use one of {', '.join(STYLES)}")


def maze_from_spec(spec: tuple) -> Maze:
    """A maze from ``(size, seed)`` (labmaze) or ``(size, seed, style)``."""
    return make_maze(int(spec[0]), int(spec[1]), str(spec[2]) if len(spec) > 2 else "labmaze")
