"""An SB3 features extractor with our controller's per-view encoder (SB3's NatureCNN needs
at least 36x36 images; ours are 32x32)."""

from __future__ import annotations

from contextlib import nullcontext

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from roughnav.learned.bf16 import Bf16Linear
from roughnav.learned.encoder import VIEW_FEATURES, ViewEncoder
from roughnav.roughmap import N_DIRECTIONS


class PanoramaGoalExtractor(BaseFeaturesExtractor):
    """Dict(observation, desired_goal) of (24, H, W) stacks -> 8192 features.

    One ViewEncoder is shared over the 8 views of the observation and of the goal, like our
    controller: channels_last, under bf16 autocast with ``precision="bfloat16"`` (a resolved
    precision, see ``roughnav.learned.precision``).
    """

    def __init__(self, observation_space: gym.spaces.Dict, precision: str = "float32") -> None:
        super().__init__(observation_space, features_dim=2 * N_DIRECTIONS * VIEW_FEATURES)
        if precision not in ("float32", "bfloat16"):
            raise ValueError(f"precision {precision!r}: use float32 or bfloat16")
        self.encoder = ViewEncoder().to(memory_format=torch.channels_last)
        self.bf16 = precision == "bfloat16"

    def _encode(self, stacked: torch.Tensor) -> torch.Tensor:
        b, c, h, w = stacked.shape
        views = stacked.reshape(b * (c // 3), 3, h, w)  # SB3 already scaled images to [0, 1]
        kind = views.device.type
        context = torch.autocast(kind, dtype=torch.bfloat16) if self.bf16 else nullcontext()
        views = views.contiguous(memory_format=torch.channels_last)
        with context:
            features = self.encoder(views)
        return features.float().reshape(b, -1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        """Observation and goal features, concatenated."""
        obs = self._encode(observations["observation"])
        goal = self._encode(observations["desired_goal"])
        return torch.cat([obs, goal], dim=1)


def bf16_head_layers(policy: torch.nn.Module) -> torch.nn.Module:
    """Run the first layer of an SB3 DQN policy's Q-nets (online and target) in bf16 products.

    The same precision as our controller's heads (``roughnav.learned.bf16``): the layers keep
    their float32 parameter objects, so an optimiser built over them stays valid. Returns the
    policy.
    """
    for qnet in (policy.q_net, policy.q_net_target):
        first = qnet.q_net[0]
        if isinstance(first, torch.nn.Linear) and not isinstance(first, Bf16Linear):
            qnet.q_net[0] = Bf16Linear.sharing(first)
    return policy
