"""Task sets of the paper's protocol (Section 5): start-goal pairs at exact true distances.

For each distance, N pairs are drawn uniformly among all unordered pairs of free cells at
exactly that shortest-path distance, with a fixed seed, and each is reversed with probability
0.5 (the authors' code, docs/field-notes.md). When a maze has fewer such pairs than N, they are
drawn with
replacement; a distance the maze lacks is reported as missing, never silently dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roughnav.maze.core import Cell, Maze

DEFAULT_DISTANCES: tuple[int, ...] = (1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50)
DEFAULT_TASKS = 50


@dataclass(frozen=True)
class Task:
    """One start-goal pair at a true distance."""

    distance: int
    index: int
    start: Cell
    goal: Cell


@dataclass(frozen=True)
class TaskSet:
    """The tasks of one maze, by distance, and the distances the maze lacks."""

    maze_name: str
    tasks: dict[int, tuple[Task, ...]]
    missing: tuple[int, ...]


def sample_tasks(
    maze: Maze,
    distances: Sequence[int] = DEFAULT_DISTANCES,
    n_tasks: int = DEFAULT_TASKS,
    seed: int = 0,
) -> TaskSet:
    """Draw n_tasks start-goal pairs at each distance, reproducibly from (seed, maze, distance)."""
    dist = maze.distances
    cells = maze.free_cells
    maze_key = int(maze.digest[:8], 16)
    tasks: dict[int, tuple[Task, ...]] = {}
    missing = []
    for d in distances:
        i, j = np.nonzero(np.triu(dist == d, k=1))
        if len(i) == 0:
            missing.append(int(d))
            continue
        rng = np.random.default_rng([seed, maze_key, int(d)])
        picks = rng.choice(len(i), size=n_tasks, replace=len(i) < n_tasks)
        flips = rng.random(n_tasks) < 0.5
        chosen = []
        for k, (pick, flip) in enumerate(zip(picks, flips, strict=True)):
            a, b = tuple(int(v) for v in cells[i[pick]]), tuple(int(v) for v in cells[j[pick]])
            start, goal = (b, a) if flip else (a, b)
            chosen.append(Task(distance=int(d), index=k, start=start, goal=goal))  # type: ignore[arg-type]
        tasks[int(d)] = tuple(chosen)
    return TaskSet(maze_name=maze.name, tasks=tasks, missing=tuple(missing))
