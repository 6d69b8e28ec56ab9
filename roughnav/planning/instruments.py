"""Scripted instruments: named stand-ins for the learned parts, for tests and upper bounds.

None of these is the paper's method. They see privileged information (the true maze) and
exist to test the planner before any network is trained, and to bound what a perfect
generator or controller would achieve:

- ``GroundTruthGenerator``: the true panorama of a landmark cell (a perfect CVAE).
- ``ScriptedController``: recognises the cells that the observation and goal panoramas show
  (exact match, else nearest panorama) and steps along the true shortest path; it can be made
  to fail, permanently and seeded, on chosen directed edges or a random fraction of them.
- ``RandomController``: uniformly random actions, seeded per episode.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from roughnav.maze.core import MOVES, Cell, Maze
from roughnav.roughmap import RoughMap
from roughnav.sim.renderer import cell_centre

Edge = tuple[Cell, Cell]


class GroundTruthGenerator:
    """Returns the maze's true panorama at a landmark (an instrument, not a model).

    A landmark the rough map shows free but that is a wall in the true maze (a fake corridor)
    has no true view: it gets an all-black panorama, which matches no real observation.
    """

    def __init__(self, maze: Maze, panoramas: np.ndarray) -> None:
        self.maze = maze
        self.panoramas = panoramas

    def landmark(self, roughmap: RoughMap, cell: Cell) -> np.ndarray:
        """The true panorama at cell (black if the cell is a wall in the true maze)."""
        if not self.maze.is_free(cell):
            return np.zeros_like(self.panoramas[0])
        return self.panoramas[self.maze.cell_index[cell]]


def directed_edges(maze: Maze) -> list[Edge]:
    """Every directed edge between 4-neighbouring free cells of the true maze, sorted."""
    edges = []
    for r, c in maze.free_cells:
        for dr, dc in MOVES:
            if maze.is_free((r + dr, c + dc)):
                edges.append(((int(r), int(c)), (int(r + dr), int(c + dc))))
    return sorted(edges)


def sample_failing_edges(maze: Maze, fraction: float, seed: int) -> frozenset[Edge]:
    """A seeded random fraction of the maze's directed edges."""
    edges = directed_edges(maze)
    rng = np.random.default_rng(seed)
    k = int(round(fraction * len(edges)))
    chosen = rng.choice(len(edges), size=k, replace=False) if k else []
    return frozenset(edges[i] for i in chosen)


#: Index returned for a panorama that shows no cell (the blank view of a fake corridor).
UNRECOGNISED = -1


class PanoramaIndex:
    """Recognises which cell a panorama shows: exact bytes, else the nearest (L2) panorama.

    An all-black panorama (GroundTruthGenerator's view of a cell that is a wall in the true
    maze) shows no cell and maps to UNRECOGNISED.
    """

    def __init__(self, panoramas: np.ndarray) -> None:
        self._flat = panoramas.reshape(len(panoramas), -1).astype(np.float32)
        self._norms = (self._flat**2).sum(axis=1)
        self._exact = {p.tobytes(): i for i, p in enumerate(panoramas)}

    def lookup(self, panoramas: np.ndarray) -> np.ndarray:
        """Cell indices (B,) for panoramas (B, 8, H, W, 3)."""
        out = np.empty(len(panoramas), dtype=np.int64)
        misses = []
        for i, pano in enumerate(panoramas):
            hit = self._exact.get(np.ascontiguousarray(pano).tobytes())
            if hit is None and not pano.any():
                out[i] = UNRECOGNISED
            elif hit is None:
                misses.append(i)
            else:
                out[i] = hit
        if misses:
            q = panoramas[misses].reshape(len(misses), -1).astype(np.float32)
            d2 = self._norms[None, :] - 2.0 * q @ self._flat.T
            out[misses] = d2.argmin(axis=1)
        return out


#: World (x, y) direction of each action's acceleration (row 0 is north, so -dr is +y).
ACTION_DIRECTIONS = np.array([[dc, -dr] for dr, dc in MOVES], dtype=np.float64)


def towards(maze: Maze, position: np.ndarray, cell: Cell) -> int:
    """The action whose acceleration points most nearly at a tile's centre from (x, y)."""
    offset = np.asarray(cell_centre(maze, cell)) - np.asarray(position, dtype=np.float64)
    return int(np.argmax(ACTION_DIRECTIONS @ offset))


class ScriptedController:
    """Steps along the true shortest path to the recognised goal cell (an instrument).

    On a failing directed edge it never makes the intended move: it bumps into a wall when one
    is adjacent (staying put), otherwise it takes another open move fixed per edge by the seed.
    A goal it cannot recognise (a fake corridor's blank view) is treated the same way. Inside
    the goal's tile (the continuous env, which counts a landmark reached within a radius of
    the tile centre) it accelerates towards the centre (pushing on in its last direction
    there would carry it past the centre under momentum and fail about half of the edges).
    """

    def __init__(
        self,
        maze: Maze,
        panoramas: np.ndarray,
        failing_edges: Iterable[Edge] = (),
        seed: int = 0,
    ) -> None:
        self.maze = maze
        self.index = PanoramaIndex(panoramas)
        self.failing_edges = frozenset(failing_edges)
        self._seed = seed

    def _greedy(self, cell: Cell, goal: Cell) -> int:
        maze = self.maze
        if cell == goal:
            return 0
        d = maze.distances[maze.cell_index[cell], maze.cell_index[goal]]
        for action in range(len(MOVES)):
            nxt = maze.step(cell, action)
            if nxt != cell and maze.distances[maze.cell_index[nxt], maze.cell_index[goal]] < d:
                return action
        return 0  # unreachable goal: nothing better to do

    def _failure_action(self, cell: Cell, intended: int) -> int:
        maze = self.maze
        bumps = [a for a in range(len(MOVES)) if maze.step(cell, a) == cell]
        if bumps:
            return bumps[0]
        others = [a for a in range(len(MOVES)) if a != intended]
        rng = np.random.default_rng([self._seed, cell[0], cell[1], intended])
        return int(others[rng.integers(len(others))])

    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """Shortest-path actions between the cells the panoramas are recognised as."""
        free = self.maze.free_cells
        cells = [(int(free[c][0]), int(free[c][1])) for c in self.index.lookup(observations)]
        goal_cells = [
            None if g == UNRECOGNISED else (int(free[g][0]), int(free[g][1]))
            for g in self.index.lookup(goals)
        ]
        return self._actions(cells, goal_cells)

    def act_from_cells(
        self,
        cells: list[Cell],
        goal_cells: list[Cell],
        keys: list[int],
        positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """The same from the true cells (what the navigator hands an instrument): no
        recognition, so places that look alike under one wall theme cannot fool it; with
        ``positions`` (world x, y) it steers to the goal tile's centre once inside it."""
        goals = [g if g is not None and self.maze.is_free(g) else None for g in goal_cells]
        return self._actions([(int(c[0]), int(c[1])) for c in cells], goals, positions)

    def _actions(
        self,
        cells: list[Cell],
        goal_cells: list[Cell | None],
        positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """Shortest-path actions, or the edge's failure action on a failing edge; a goal that
        is no free cell (a fake corridor) fails the same way."""
        actions = np.empty(len(cells), dtype=np.int64)
        for i, (cell, goal) in enumerate(zip(cells, goal_cells, strict=True)):
            if goal is None:
                actions[i] = self._failure_action(cell, -1)
                continue
            if cell == goal and positions is not None:
                actions[i] = towards(self.maze, positions[i], goal)
                continue
            action = self._greedy(cell, goal)
            nxt = self.maze.step(cell, action)
            if (cell, nxt) in self.failing_edges:
                action = self._failure_action(cell, action)
            actions[i] = action
        return actions

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> np.ndarray:
        """1 where the observation and the goal are recognised as the same cell, else 0."""
        goal_cells = self.index.lookup(goals)
        same = (self.index.lookup(observations) == goal_cells) & (goal_cells != UNRECOGNISED)
        return same.astype(np.float64)


class RandomController:
    """Uniformly random actions; each episode key has its own seeded stream."""

    def __init__(self, seed: int = 0, n_actions: int = len(MOVES)) -> None:
        self.seed = seed
        self.n_actions = n_actions
        self._streams: dict[int, np.random.Generator] = {}

    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """A random action per row, from that row's episode stream."""
        out = np.empty(len(keys), dtype=np.int64)
        for i, key in enumerate(keys):
            if key not in self._streams:
                self._streams[key] = np.random.default_rng([self.seed, key])
            out[i] = self._streams[key].integers(self.n_actions)
        return out

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> None:
        """No reach head."""
        return None
