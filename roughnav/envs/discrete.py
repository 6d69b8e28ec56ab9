"""The discrete maze env: 4 actions that each move one tile (paper Section 5).

Observations are the 8-view panorama at the agent's tile, taken from the maze's panorama cache
(``naive_render=True`` renders every step instead, for the benchmark). A move into a wall leaves
the agent in place. Reward is 0 on reaching the goal tile, which ends the episode, and -1
otherwise; the step budget truncates it (docs/field-notes.md).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from roughnav.envs.common import choose_start_goal, resolve_maze
from roughnav.maze import ACTION_NAMES, Cell, Maze
from roughnav.roughmap import N_DIRECTIONS
from roughnav.sim import PanoramaRenderer, RenderSettings, default_cache, default_render_settings

DEFAULT_MAX_STEPS = 100


class DiscreteMazeEnv(gym.Env):
    """Tile-by-tile navigation seen through panoramas; the true cell is in ``info``."""

    metadata = {"render_modes": ["rgb_array"]}
    action_names = ACTION_NAMES

    def __init__(
        self,
        maze: Maze | None = None,
        size: int | None = None,
        maze_seed: int = 0,
        maze_file: str | os.PathLike[str] | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
        render_settings: RenderSettings | None = None,
        panoramas: np.ndarray | None = None,
        cache_root: str | os.PathLike[str] | None = None,
        naive_render: bool = False,
        render_mode: str | None = None,
    ) -> None:
        self.maze = resolve_maze(maze, size, maze_seed, maze_file)
        self.render_settings = render_settings or default_render_settings()
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        self.naive_render = naive_render
        res = self.render_settings.resolution
        if panoramas is None:
            panoramas = default_cache(cache_root).get(self.maze, self.render_settings)
        self.panoramas = panoramas
        self._renderer = PanoramaRenderer(self.maze, self.render_settings) if naive_render else None
        self.observation_space = spaces.Box(0, 255, (N_DIRECTIONS, res, res, 3), np.uint8)
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.cell: Cell = (0, 0)
        self.goal: Cell = (0, 0)
        self.steps = 0

    # -- panoramas ---------------------------------------------------------------------------
    def panorama(self, cell: Cell) -> np.ndarray:
        """The panorama at a free cell (rendered now when naive_render is set)."""
        if self._renderer is not None:
            return self._renderer.cell_panorama(cell)
        return self.panoramas[self.maze.cell_index[cell]]

    @property
    def goal_panorama(self) -> np.ndarray:
        """The true panorama at the goal tile."""
        return self.panorama(self.goal)

    def _info(self) -> dict[str, Any]:
        return {
            "cell": self.cell,
            "goal": self.goal,
            "cell_index": int(self.maze.cell_index[self.cell]),
            "goal_index": int(self.maze.cell_index[self.goal]),
            "steps": self.steps,
            "is_success": self.cell == self.goal,
        }

    def _observation(self) -> Any:
        return self.panorama(self.cell)

    # -- gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode; options may give 'start' and 'goal' as (row, col)."""
        super().reset(seed=seed)
        self.cell, self.goal = choose_start_goal(self.maze, options, self.np_random)
        self.steps = 0
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Move one tile; reward 0 and terminate on the goal, else -1."""
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of 0..3 ({', '.join(ACTION_NAMES)})")
        self.cell = self.maze.step(self.cell, int(action))
        self.steps += 1
        reached = self.cell == self.goal
        truncated = not reached and self.steps >= self.max_steps
        return self._observation(), 0.0 if reached else -1.0, reached, truncated, self._info()

    def render(self) -> np.ndarray:
        """The current panorama as one (res, 8*res, 3) strip."""
        return np.concatenate(list(self.panorama(self.cell)), axis=1)

    def close(self) -> None:
        """Release the naive renderer, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
