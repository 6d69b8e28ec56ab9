"""The paper's maze suites: evaluation (sizes 13..21, 20 each) and CVAE data (sizes 5..13)."""

from __future__ import annotations

from roughnav.maze.core import Maze
from roughnav.maze.generate import generate_maze

#: Section 5: 5 sizes, 20 mazes each.
EVALUATION_SIZES: tuple[int, ...] = (13, 15, 17, 19, 21)
EVALUATION_SEEDS: tuple[int, ...] = tuple(range(20))
#: Appendix B: a random policy in mazes of size <= 13, 10 mazes per size.
CVAE_SIZES: tuple[int, ...] = (5, 7, 9, 11, 13)
CVAE_SEEDS: tuple[int, ...] = tuple(range(10))


def evaluation_suite(sizes: tuple[int, ...] = EVALUATION_SIZES) -> list[Maze]:
    """The evaluation mazes, size-major, seeds 0..19."""
    return [generate_maze(size, seed) for size in sizes for seed in EVALUATION_SEEDS]


def cvae_suite(sizes: tuple[int, ...] = CVAE_SIZES) -> list[Maze]:
    """The CVAE-data mazes, size-major, seeds 0..9."""
    return [generate_maze(size, seed) for size in sizes for seed in CVAE_SEEDS]
