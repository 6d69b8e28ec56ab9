"""The two boundaries the navigator plugs learned parts into (paper Sections 4.1-4.2).

Both are batched: the evaluation runs episodes in lockstep, so one call serves many episodes.
``keys`` name the episode stream of each row, so a stateful controller (a seeded random one)
gives the same answers whether episodes run together or one at a time.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from roughnav.maze.core import Cell
from roughnav.roughmap import N_DIRECTIONS, RoughMap


@runtime_checkable
class LandmarkGenerator(Protocol):
    """Imagines the panorama at a landmark of the rough map."""

    def landmark(self, roughmap: RoughMap, cell: Cell) -> np.ndarray:
        """The (8, H, W, 3) uint8 panorama the robot should see at cell."""
        ...


@runtime_checkable
class LocalController(Protocol):
    """Drives the robot towards a goal panorama, one action per call."""

    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """Actions (B,) for observation and goal panoramas of shape (B, 8, H, W, 3)."""
        ...

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> np.ndarray | None:
        """P(observation shows the goal), (B,), or None when the controller has no such head."""
        ...


@runtime_checkable
class StateController(Protocol):
    """A controller that acts on true world states (Map Planner's input in the paper).

    The navigator hands it the robot's and the final goal's (x, y) instead of panoramas.
    """

    def act_from_states(
        self, states: np.ndarray, goal_states: np.ndarray, keys: list[int]
    ) -> np.ndarray:
        """Actions (B,) for (B, 2) robot states and (B, 2) goal states, in tiles."""
        ...

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> np.ndarray | None:
        """Always None: a state controller has no reach head."""
        ...


@runtime_checkable
class CellController(Protocol):
    """An instrument that acts on true cells: the robot's tile and the tile it is sent to.

    The navigator hands it the cells instead of asking it to recognise them in panoramas
    (under one wall theme, places alias: docs/findings.md)."""

    def act_from_cells(
        self,
        cells: list[Cell],
        goal_cells: list[Cell],
        keys: list[int],
        positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """Actions (B,) for the robot's true cells and the cells it is sent to; ``positions``
        (B, 2) are its world (x, y) in tiles, in the continuous env only (None on tiles),
        where a landmark counts as reached only within a radius of its tile's centre."""
        ...


class PatchGenerator:
    """Base of generators that see only the 3x3 patch: (patch, direction) -> view."""

    def view(self, patch: np.ndarray, direction: int) -> np.ndarray:
        """One (H, W, 3) uint8 view for a 3x3 patch and a direction index."""
        raise NotImplementedError

    def panorama(self, patch: np.ndarray) -> np.ndarray:
        """The 8 views of a patch, in roughnav's direction order."""
        return np.stack([self.view(patch, d) for d in range(N_DIRECTIONS)])

    def landmark(self, roughmap: RoughMap, cell: Cell) -> np.ndarray:
        """The panorama of the landmark's local patch."""
        return self.panorama(roughmap.patch(cell))
