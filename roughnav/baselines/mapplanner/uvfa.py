"""Map Planner's goal-conditioned value network (UVFA) on true states, and its step counts."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from roughnav.maze.core import Maze

#: Velocities are scaled by this before entering the network (tiles per second).
VELOCITY_SCALE = 2.0


class UVFA(nn.Module):
    """Q(s, ., g) from [state, goal] through an MLP."""

    def __init__(self, state_dim: int, hidden: tuple[int, ...], n_actions: int = 4) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = state_dim + 2
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_actions))
        self.net = nn.Sequential(*layers)
        self.state_dim = state_dim

    def forward(self, states: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """(B, 4) Q-values of normalised states and goals."""
        return self.net(torch.cat([states, goals], dim=1))


def normaliser(maze: Maze) -> tuple[np.ndarray, float]:
    """Per-coordinate scale of world (x, y) to about [0, 1] for a maze."""
    return np.array([maze.width, maze.height], dtype=np.float32), VELOCITY_SCALE


def normalise(states: np.ndarray, maze: Maze) -> np.ndarray:
    """World states (x, y[, vx, vy]) or goals (x, y) scaled for the network."""
    scale, velocity = normaliser(maze)
    s = np.asarray(states, dtype=np.float32).copy()
    s[..., :2] /= scale
    if s.shape[-1] > 2:
        s[..., 2:] /= velocity
    return s


def q_to_steps(q: np.ndarray | torch.Tensor, gamma: float) -> np.ndarray:
    """Actions n to achieve the goal, from Q = -(1 - gamma^(n-1)) / (1 - gamma); inf at the clip.

    Reward is -1 for each action but the one that achieves the goal, so n actions are worth
    -(1 - gamma^(n-1)) / (1 - gamma). Counting the last action too makes route costs add up:
    robot -> landmark -> goal costs exactly robot -> goal along a shortest route.
    """
    q = np.asarray(q, dtype=np.float64)
    inner = 1.0 + (1.0 - gamma) * np.minimum(q, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        steps = np.where(
            inner > 1e-6, 1.0 + np.log(np.maximum(inner, 1e-12)) / np.log(gamma), np.inf
        )
    return steps
