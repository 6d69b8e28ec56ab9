"""The goal-conditioned Dict variant of the discrete env, for SB3's HerReplayBuffer.

Keys: ``observation`` (the current panorama), ``achieved_goal`` (the same panorama: a goal is a
place, seen as its panorama) and ``desired_goal`` (the goal's panorama). Panoramas are stacked
channel-first as (24, H, W) uint8, view v in channels 3v..3v+2, because SB3 only treats 3-D
uint8 boxes as images. ``compute_reward`` is vectorised: 0 where achieved equals desired
(every cell's panorama is distinct under per-face textures), -1 elsewhere.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from roughnav.envs.common import panorama_to_channels
from roughnav.envs.discrete import DiscreteMazeEnv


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
