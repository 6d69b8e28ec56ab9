"""The goal-conditioned Q-network of the paper (Section 4.2, Appendix D).

One ViewEncoder is shared over the 8 views of the observation and of the goal (512 features a
view, 4096 a panorama). State and goal features are concatenated (8192) -> FC 1024 -> 4
Q-values. The ``pred`` variant adds a head 8192 -> 1024 -> 2 predicting that the observation
is the goal (the authors' code, NOTES 1).

Speed (NOTES 3): the encoder runs channels_last under bf16 autocast on CPU; callers encode each
distinct panorama once and index the features (``encode``, then ``q_values``).
"""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from roughnav.learned.encoder import VIEW_FEATURES, ViewEncoder, views_to_tensor
from roughnav.roughmap import N_DIRECTIONS

PANORAMA_FEATURES = N_DIRECTIONS * VIEW_FEATURES


class GoalQNetwork(nn.Module):
    """Q(o, ., g) from panorama features, and optionally P(o is g)."""

    def __init__(
        self,
        pred: bool = False,
        hidden: int = 1024,
        n_actions: int = 4,
        batch_norm: bool = False,
        fast: bool = True,
    ) -> None:
        super().__init__()
        self.pred = pred
        self.fast = fast
        self.encoder = ViewEncoder(batch_norm=batch_norm)
        self.q_head = nn.Sequential(
            nn.Linear(2 * PANORAMA_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, n_actions)
        )
        self.reach_head = (
            nn.Sequential(nn.Linear(2 * PANORAMA_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, 2))
            if pred
            else None
        )
        if fast:
            self.encoder = self.encoder.to(memory_format=torch.channels_last)

    def encode(self, panoramas: np.ndarray | torch.Tensor) -> torch.Tensor:
        """uint8 (N, 8, H, W, 3) panoramas -> float32 (N, 4096) features."""
        n = len(panoramas)
        x = views_to_tensor(panoramas)
        context = torch.autocast("cpu", dtype=torch.bfloat16) if self.fast else nullcontext()
        if self.fast:
            x = x.contiguous(memory_format=torch.channels_last)
        with context:
            features = self.encoder(x)
        return features.float().reshape(n, PANORAMA_FEATURES)

    def q_values(self, obs_features: torch.Tensor, goal_features: torch.Tensor) -> torch.Tensor:
        """(B, 4) Q-values from (B, 4096) observation and goal features."""
        return self.q_head(torch.cat([obs_features, goal_features], dim=1))

    def reach_logits(self, obs_features: torch.Tensor, goal_features: torch.Tensor) -> torch.Tensor:
        """(B, 2) log-probabilities of (not reached, reached); pred variant only."""
        if self.reach_head is None:
            raise RuntimeError("this network has no reach head (oracle variant)")
        logits = self.reach_head(torch.cat([obs_features, goal_features], dim=1))
        return torch.log_softmax(logits, dim=1)

    # The first layer of each head acts on [obs, goal]; W [obs | goal] x = W_obs obs + W_goal goal.
    # Projecting each distinct panorama once and adding projections per row is the same
    # function, and it needs one 4096-wide product per distinct panorama instead of one
    # 8192-wide product per batch row; the target network's projections of every cell can be
    # cached between hard target updates.
    def project(self, features: torch.Tensor, head: str = "q") -> tuple[torch.Tensor, torch.Tensor]:
        """First-layer partial products (observation part, goal part + bias) of a head."""
        layer = (self.q_head if head == "q" else self.reach_head)[0]  # type: ignore[index]
        # The (hidden, 8192) weight viewed as (2 * hidden, 4096) interleaves the observation and
        # goal rows. One product against the view gives both parts, and the view's backward is
        # free (slicing the weight instead materialises a zero weight-sized gradient per slice,
        # a third of an update's time).
        hidden = layer.weight.shape[0]
        both = F.linear(features, layer.weight.view(2 * hidden, PANORAMA_FEATURES))
        both = both.view(-1, hidden, 2)
        return both[:, :, 0], both[:, :, 1] + layer.bias

    def q_from_projections(self, obs_proj: torch.Tensor, goal_proj: torch.Tensor) -> torch.Tensor:
        """Q-values from per-row observation and goal projections."""
        return self.q_head[2](F.relu(obs_proj + goal_proj))

    def reach_from_projections(
        self, obs_proj: torch.Tensor, goal_proj: torch.Tensor
    ) -> torch.Tensor:
        """Reach log-probabilities from per-row projections of the reach head."""
        if self.reach_head is None:
            raise RuntimeError("this network has no reach head (oracle variant)")
        return torch.log_softmax(self.reach_head[2](F.relu(obs_proj + goal_proj)), dim=1)

    def forward(self, observations: np.ndarray, goals: np.ndarray) -> torch.Tensor:
        """Q-values for raw panoramas (no deduplication)."""
        return self.q_values(self.encode(observations), self.encode(goals))
