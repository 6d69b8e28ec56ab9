"""Mazes: generation, DeepMind Lab files, suites and true distances."""

from roughnav.maze.core import ACTION_NAMES, MOVES, UNREACHABLE, Cell, Maze
from roughnav.maze.dmlab import parse_dmlab, read_dmlab, write_dmlab
from roughnav.maze.generate import STYLES, check_size, generate_maze, make_maze, maze_from_spec
from roughnav.maze.suites import (
    CVAE_SEEDS,
    CVAE_SIZES,
    EVALUATION_SEEDS,
    EVALUATION_SIZES,
    cvae_suite,
    evaluation_suite,
)

__all__ = [
    "ACTION_NAMES",
    "CVAE_SEEDS",
    "CVAE_SIZES",
    "EVALUATION_SEEDS",
    "EVALUATION_SIZES",
    "MOVES",
    "STYLES",
    "UNREACHABLE",
    "Cell",
    "Maze",
    "check_size",
    "cvae_suite",
    "evaluation_suite",
    "generate_maze",
    "make_maze",
    "maze_from_spec",
    "parse_dmlab",
    "read_dmlab",
    "write_dmlab",
]
