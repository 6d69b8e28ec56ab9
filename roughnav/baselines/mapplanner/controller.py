"""Map Planner at evaluation time: landmarks of one maze, a graph per goal, a subgoal per step.

For a maze it was trained in, the landmark buffer is the checkpoint's pool of achieved goals
in that maze. For an unseen maze it is seeded with ``seed_states`` true states (tile centres)
drawn at random from the new maze, as the paper did. The UVFA's Q, read as step counts, gives
every edge weight and the robot's distance to every node.
"""

from __future__ import annotations

import numpy as np
import torch

from roughnav.baselines.mapplanner.config import MapPlannerConfig
from roughnav.baselines.mapplanner.graph import (
    choose_subgoal,
    clip_edges,
    select_landmarks,
    value_iteration,
)
from roughnav.baselines.mapplanner.uvfa import UVFA, normalise, q_to_steps
from roughnav.maze import Maze
from roughnav.sim.renderer import cell_centre


class MapPlannerController:
    """A StateController: Map Planner's next action from true robot and goal states."""

    def __init__(
        self,
        network: UVFA,
        config: MapPlannerConfig,
        maze: Maze,
        pool: np.ndarray | None,
        seed: int = 0,
    ) -> None:
        self.network, self.config, self.maze, self.seed = network, config, maze, seed
        rng = np.random.default_rng([seed, int(maze.digest[:8], 16)])
        self.seen = pool is not None and len(pool) > 0
        if not self.seen:
            cells = maze.free_cells[rng.integers(len(maze.free_cells), size=config.seed_states)]
            pool = np.array([cell_centre(maze, tuple(c)) for c in cells], dtype=np.float32)
        self.landmarks = select_landmarks(
            pool, config.initial_sample, config.n_landmarks, rng
        ).astype(np.float32)
        self._between = self.steps(self._as_states(self.landmarks), self.landmarks)
        self._graphs: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}
        self._streams: dict[int, np.random.Generator] = {}

    def _as_states(self, points: np.ndarray) -> np.ndarray:
        """Goal-space points as states at rest (velocity 0 in the continuous env)."""
        extra = self.network.state_dim - 2
        return np.concatenate([points, np.zeros((len(points), extra), np.float32)], axis=1)

    def steps(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(len(states), len(goals)) estimated steps: -max_a Q read as a step count."""
        ns, ng = len(states), len(goals)
        s = np.repeat(normalise(states, self.maze), ng, axis=0)
        g = np.tile(normalise(goals, self.maze), (ns, 1))
        with torch.no_grad():
            q = self.network(torch.from_numpy(s), torch.from_numpy(g)).max(dim=1).values
        return q_to_steps(q.numpy(), self.config.gamma).reshape(ns, ng)

    def graph(self, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clipped weights over landmarks + goal (last node) and every node's steps to goal."""
        key = (float(goal[0]), float(goal[1]))
        if key not in self._graphs:
            n = len(self.landmarks)
            w = np.full((n + 1, n + 1), np.inf)
            w[:n, :n] = self._between
            w[:n, n] = self.steps(self._as_states(self.landmarks), goal[None])[:, 0]
            weights = clip_edges(w, self.config.clip, goal=n)
            self._graphs[key] = (weights, value_iteration(weights, n, self.config.iterations))
        return self._graphs[key]

    def subgoals(self, states: np.ndarray, goal_states: np.ndarray, keys: list[int]) -> np.ndarray:
        """(B, 2) next subgoal of every row: the goal when near, else a sampled landmark."""
        out = np.empty((len(states), 2), np.float32)
        for i, (state, goal, key) in enumerate(zip(states, goal_states, keys, strict=True)):
            _, to_goal = self.graph(goal)
            nodes = np.concatenate([self.landmarks, goal[None]])
            to_nodes = self.steps(state[None], nodes)[0]
            if key not in self._streams:
                self._streams[key] = np.random.default_rng([self.seed, key])
            c = self.config
            node = choose_subgoal(
                to_nodes, to_goal, len(nodes) - 1, c.goal_near, c.heat, self._streams[key]
            )
            out[i] = nodes[node]
        return out

    def act_from_states(
        self, states: np.ndarray, goal_states: np.ndarray, keys: list[int]
    ) -> np.ndarray:
        """Greedy action towards each row's subgoal."""
        subgoals = self.subgoals(np.asarray(states, np.float32), goal_states, keys)
        with torch.no_grad():
            q = self.network(
                torch.from_numpy(normalise(states, self.maze)),
                torch.from_numpy(normalise(subgoals, self.maze)),
            )
        return q.argmax(dim=1).numpy()

    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """Map Planner needs true states; the navigator calls act_from_states instead."""
        raise TypeError("MapPlannerController acts on true states: use act_from_states")

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> None:
        """No reach head."""
        return None
