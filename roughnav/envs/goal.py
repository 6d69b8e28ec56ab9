"""Goal-conditioned Dict variants of the discrete and continuous envs, for SB3's HER.

Keys: ``observation`` (the current panorama), ``achieved_goal`` (the same panorama: a goal is a
place, seen as its panorama) and ``desired_goal`` (the goal's panorama). Panoramas are stacked
channel-first as (24, H, W) uint8, view v in channels 3v..3v+2, because SB3 only treats 3-D
uint8 boxes as images. ``compute_reward`` is vectorised: 0 where achieved equals desired
(every cell's panorama is distinct under per-face textures), -1 elsewhere.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from roughnav.envs.common import panorama_to_channels
from roughnav.envs.continuous import ContinuousMazeEnv
from roughnav.envs.discrete import DiscreteMazeEnv
from roughnav.sim.renderer import cell_centre


class GoalMazeEnv(DiscreteMazeEnv):
    """DiscreteMazeEnv with Dict observations (observation, achieved_goal, desired_goal)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        res = self.render_settings.resolution
        image = spaces.Box(0, 255, (24, res, res), np.uint8)
        self.observation_space = spaces.Dict(
            {"observation": image, "achieved_goal": image, "desired_goal": image}
        )

    def _observation(self) -> dict[str, np.ndarray]:
        current = panorama_to_channels(self.panorama(self.cell))
        return {
            "observation": current,
            "achieved_goal": current.copy(),
            "desired_goal": panorama_to_channels(self.goal_panorama),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray | float:
        """0 where the achieved panorama equals the desired one, -1 elsewhere (batched)."""
        achieved = np.asarray(achieved_goal)
        desired = np.asarray(desired_goal)
        same = np.all(achieved == desired, axis=(-3, -2, -1))
        reward = np.where(same, 0.0, -1.0).astype(np.float32)
        return float(reward) if reward.ndim == 0 else reward


class GoalContinuousEnv(ContinuousMazeEnv):
    """ContinuousMazeEnv with Dict observations for SB3's HerReplayBuffer.

    ``achieved_goal`` is the tile-centre panorama of the current tile while the robot is within
    the reach radius of that centre, and the rendered observation otherwise, so that byte
    equality with a goal (a tile-centre panorama) means exactly "within the reach radius of
    the goal" for real goals, and relabelled goals stay consistent with it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        res = self.render_settings.resolution
        image = spaces.Box(0, 255, (24, res, res), np.uint8)
        self.observation_space = spaces.Dict(
            {"observation": image, "achieved_goal": image, "desired_goal": image}
        )

    def _dict(self, panorama: np.ndarray) -> dict[str, np.ndarray]:
        cell = self.cell
        cx, cy = cell_centre(self.maze, cell)
        x, y = self.physics.position
        near = self.maze.is_free(cell) and np.hypot(x - cx, y - cy) <= self.reach_radius
        achieved = self.panorama(cell) if near else panorama
        return {
            "observation": panorama_to_channels(panorama),
            "achieved_goal": panorama_to_channels(achieved),
            "desired_goal": panorama_to_channels(self.goal_panorama),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """As ContinuousMazeEnv.reset, with a Dict observation."""
        obs, info = super().reset(seed=seed, options=options)
        return self._dict(obs), info

    def step(self, action: int) -> Any:
        """As ContinuousMazeEnv.step, with a Dict observation."""
        obs, reward, terminated, truncated, info = super().step(action)
        return self._dict(obs), reward, terminated, truncated, info

    compute_reward = GoalMazeEnv.compute_reward


class AlternatingGoalEnv(gym.Env):
    """Several goal envs of one kind behind one env, switching maze every `every` episodes.

    Multi-maze training (Appendix A) for SB3 agents, which train on a single env.
    """

    def __init__(self, envs: list[gym.Env], every: int = 100) -> None:
        if not envs:
            raise ValueError("AlternatingGoalEnv needs at least one env")
        self.envs, self.every = envs, max(int(every), 1)
        self.observation_space = envs[0].observation_space
        self.action_space = envs[0].action_space
        self.episodes = 0
        self.current = envs[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the maze whose turn it is."""
        super().reset(seed=seed)
        self.current = self.envs[(self.episodes // self.every) % len(self.envs)]
        self.episodes += 1
        if seed is not None:
            for k, env in enumerate(self.envs):
                env.reset(seed=seed + k)
        return self.current.reset(options=options)

    def step(self, action: int) -> Any:
        """Step the current maze."""
        return self.current.step(action)

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Byte equality of panoramas, as in every goal env."""
        return GoalMazeEnv.compute_reward(self.current, achieved_goal, desired_goal, info)  # type: ignore[arg-type]

    def close(self) -> None:
        """Close every maze's env."""
        for env in self.envs:
            env.close()
