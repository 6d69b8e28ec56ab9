"""The continuous maze env: 4 actions that each apply an acceleration (paper Section 5.5).

A sphere moves under pybullet physics with damping and wall collisions; the panorama at its
position is rendered every step, in a client of its own. The goal is reached within
``reach_radius`` tiles of the goal tile's centre.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from roughnav.envs.common import choose_start_goal, resolve_maze
from roughnav.envs.discrete import DEFAULT_MAX_STEPS
from roughnav.maze import ACTION_NAMES, Cell, Maze
from roughnav.roughmap import N_DIRECTIONS
from roughnav.sim import (
    MazePhysics,
    PanoramaRenderer,
    PhysicsSettings,
    RenderSettings,
    cell_centre,
    default_cache,
    default_render_settings,
    world_to_cell,
)

DEFAULT_REACH_RADIUS = 0.3


class ContinuousMazeEnv(gym.Env):
    """Acceleration control seen through panoramas; position and cell are in ``info``, and
    ``reached_cell``: the tile whose centre the agent is within reach of (-1 between)."""

    metadata = {"render_modes": ["rgb_array"]}
    action_names = ACTION_NAMES

    def __init__(
        self,
        maze: Maze | None = None,
        size: int | None = None,
        maze_seed: int = 0,
        maze_file: str | os.PathLike[str] | None = None,
        max_steps: int = DEFAULT_MAX_STEPS,
        reach_radius: float = DEFAULT_REACH_RADIUS,
        physics: PhysicsSettings | None = None,
        render_settings: RenderSettings | None = None,
        cache_root: str | os.PathLike[str] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.maze = resolve_maze(maze, size, maze_seed, maze_file)
        self.render_settings = render_settings or default_render_settings()
        self.max_steps = int(max_steps)
        self.reach_radius = float(reach_radius)
        if self.reach_radius <= 0:
            raise ValueError(f"reach_radius {reach_radius} must be positive")
        self.render_mode = render_mode
        self.physics = MazePhysics(self.maze, physics)
        self.renderer = PanoramaRenderer(self.maze, self.render_settings, cache_root)
        self.panoramas = default_cache(cache_root).get(self.maze, self.render_settings)
        res = self.render_settings.resolution
        self.observation_space = spaces.Box(0, 255, (N_DIRECTIONS, res, res, 3), np.uint8)
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.goal: Cell = (0, 0)
        self.steps = 0
        self._last = np.zeros((N_DIRECTIONS, res, res, 3), np.uint8)

    @property
    def position(self) -> np.ndarray:
        """World (x, y) of the agent, in tiles."""
        return self.physics.position

    @property
    def cell(self) -> Cell:
        """The tile under the agent."""
        return world_to_cell(self.maze, *self.physics.position)

    @property
    def goal_panorama(self) -> np.ndarray:
        """The true panorama at the goal tile's centre."""
        return self.panoramas[self.maze.cell_index[self.goal]]

    def panorama(self, cell: Cell) -> np.ndarray:
        """The cached panorama at a tile centre."""
        return self.panoramas[self.maze.cell_index[cell]]

    def distance_to_goal(self) -> float:
        """Euclidean distance from the agent to the goal tile's centre, in tiles."""
        gx, gy = cell_centre(self.maze, self.goal)
        x, y = self.physics.position
        return float(np.hypot(x - gx, y - gy))

    def reached_cell(self) -> int:
        """The free-cell index of the tile whose centre is within reach_radius, else -1."""
        cell = self.cell
        if not self.maze.is_free(cell):
            return -1
        cx, cy = cell_centre(self.maze, cell)
        x, y = self.physics.position
        if np.hypot(x - cx, y - cy) > self.reach_radius:
            return -1
        return int(self.maze.cell_index[cell])

    def _info(self) -> dict[str, Any]:
        reached = self.distance_to_goal() <= self.reach_radius
        return {
            "cell": self.cell,
            "reached_cell": self.reached_cell(),
            "goal": self.goal,
            "position": tuple(float(v) for v in self.physics.position),
            "velocity": tuple(float(v) for v in self.physics.velocity),
            "steps": self.steps,
            "is_success": reached,
        }

    def _observe(self) -> np.ndarray:
        self._last = self.renderer.panorama(*self.physics.position)
        return self._last

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start at rest at the start tile's centre; options may give 'start' and 'goal'."""
        super().reset(seed=seed)
        start, self.goal = choose_start_goal(self.maze, options, self.np_random)
        self.physics.reset(*cell_centre(self.maze, start))
        self.steps = 0
        return self._observe(), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Accelerate one env step; reward 0 and terminate within reach_radius of the goal."""
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of 0..3 ({', '.join(ACTION_NAMES)})")
        self.physics.step(int(action))
        self.steps += 1
        info = self._info()
        reached = bool(info["is_success"])
        truncated = not reached and self.steps >= self.max_steps
        return self._observe(), 0.0 if reached else -1.0, reached, truncated, info

    def state(self) -> dict[str, Any]:
        """What the env holds between steps: position, velocity, goal and step count (plain
        lists, for a resume file)."""
        return {
            "position": [float(v) for v in self.physics.position],
            "velocity": [float(v) for v in self.physics.velocity],
            "goal": list(self.goal),
            "steps": self.steps,
        }

    def set_state(self, state: dict[str, Any]) -> np.ndarray:
        """Take up a ``state()``; returns the observation there (the panorama at the
        position), as the step that left the env in it returned."""
        self.physics.set_state(*state["position"], *state["velocity"])
        self.goal = (int(state["goal"][0]), int(state["goal"][1]))
        self.steps = int(state["steps"])
        return self._observe()

    def render(self) -> np.ndarray:
        """The last panorama as one (res, 8*res, 3) strip."""
        return np.concatenate(list(self._last), axis=1)

    def close(self) -> None:
        """Release both pybullet clients."""
        self.renderer.close()
        self.physics.close()
