"""The goal-conditioned Q-network of the paper (Section 4.2, Appendix D).

One ViewEncoder is shared over the 8 views of the observation and of the goal (512 features a
view, 4096 a panorama). State and goal features are concatenated (8192) -> FC 1024 -> 4
Q-values. The ``pred`` variant adds a head 8192 -> 1024 -> 2 predicting that the observation
is the goal (the authors' code, docs/field-notes.md).

Speed: the encoder runs channels_last, under bf16 autocast where the CPU has native
bf16 (``precision``, chosen by ``roughnav.learned.precision``); callers encode each distinct
panorama once and index the features (``encode``, then ``q_values``). Each head's first
layer acts on [observation, goal] and is kept as two weights (``PairLinear``), so a panorama is
projected only through the half it is used for, once per batch (``project``).
"""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from roughnav.learned.bf16 import linear
from roughnav.learned.encoder import VIEW_FEATURES, ViewEncoder, views_to_tensor
from roughnav.roughmap import N_DIRECTIONS

PANORAMA_FEATURES = N_DIRECTIONS * VIEW_FEATURES


class PairLinear(nn.Module):
    """A linear layer on [obs, goal] kept as two weights: W [o; g] + b = W_o o + W_g g + b.

    The same function as ``nn.Linear(2 * half, out)`` (same initialisation: one draw of the full
    weight, split), with the halves as separate parameters. Each distinct panorama of a batch is
    then projected once through the half it is used for. A single (1024, 8192) float32 weight's
    gradient is just over 32 MiB, which glibc serves with a fresh mmap per update (page faults
    every time); each 16 MiB half is reused from the heap. Measured here, fwd + bwd of 75 rows
    on 2 threads: one weight 35-37 ms, two halves 29-31 ms, two halves on subsets 24-29 ms.
    ``bf16`` runs the products in bf16 (``roughnav.learned.bf16``). Loads checkpoints with the
    single ``weight`` of an ``nn.Linear``.
    """

    def __init__(self, half: int, out: int, bf16: bool = False) -> None:
        super().__init__()
        full = nn.Linear(2 * half, out)
        self.half = half
        self.bf16 = bf16
        self.obs_weight = nn.Parameter(full.weight.detach()[:, :half].clone())
        self.goal_weight = nn.Parameter(full.weight.detach()[:, half:].clone())
        self.bias = nn.Parameter(full.bias.detach().clone())
        self._register_load_state_dict_pre_hook(self._split_full_weight)

    def _split_full_weight(self, state_dict: dict, prefix: str, *args: object) -> None:
        weight = state_dict.pop(prefix + "weight", None)
        if weight is not None:
            state_dict[prefix + "obs_weight"] = weight[:, : self.half]
            state_dict[prefix + "goal_weight"] = weight[:, self.half :]

    def obs(self, features: torch.Tensor) -> torch.Tensor:
        """W_o o for (N, half) observation features."""
        return linear(features, self.obs_weight, None, self.bf16)

    def goal(self, features: torch.Tensor) -> torch.Tensor:
        """W_g g + b for (N, half) goal features."""
        return linear(features, self.goal_weight, self.bias, self.bf16)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The layer on concatenated (B, 2 * half) [obs, goal] rows."""
        return self.obs(x[:, : self.half]) + self.goal(x[:, self.half :])


class GoalQNetwork(nn.Module):
    """Q(o, ., g) from panorama features, and optionally P(o is g)."""

    def __init__(
        self,
        pred: bool = False,
        hidden: int = 1024,
        n_actions: int = 4,
        batch_norm: bool = False,
        precision: str = "float32",
    ) -> None:
        super().__init__()
        self.pred = pred
        self.hidden = hidden
        self.encoder = ViewEncoder(batch_norm=batch_norm)
        self.q_head = nn.Sequential(
            PairLinear(PANORAMA_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, n_actions)
        )
        self.reach_head = (
            nn.Sequential(PairLinear(PANORAMA_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, 2))
            if pred
            else None
        )
        self.encoder = self.encoder.to(memory_format=torch.channels_last)
        self.set_precision(precision)

    def set_precision(self, precision: str) -> None:
        """``bfloat16``: bf16 autocast in the encoder and bf16 head products; or ``float32``.

        The encoder is channels_last either way (fwd + bwd over 600 views here: float32
        contiguous 237 ms, channels_last 144 ms; forced AVX2 278 and 241 ms).
        """
        if precision not in ("float32", "bfloat16"):
            raise ValueError(f"precision {precision!r}: use float32 or bfloat16")
        self.precision = precision
        for head in (self.q_head, self.reach_head):
            if head is not None:
                head[0].bf16 = precision == "bfloat16"

    @property
    def bf16(self) -> bool:
        """Whether products run in bf16."""
        return self.precision == "bfloat16"

    @property
    def device(self) -> torch.device:
        """The device the parameters live on."""
        return self.q_head[2].weight.device

    def encode(self, panoramas: np.ndarray | torch.Tensor) -> torch.Tensor:
        """uint8 (N, 8, H, W, 3) panoramas (host or device) -> float32 (N, 4096) features.

        Host panoramas cross to the network's device as uint8 (a quarter of float32's bytes)."""
        n = len(panoramas)
        device = self.device
        x = views_to_tensor(panoramas, device)
        kind = device.type
        context = torch.autocast(kind, dtype=torch.bfloat16) if self.bf16 else nullcontext()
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

    def _first(self, head: str) -> PairLinear:
        if head == "reach" and self.reach_head is None:
            raise RuntimeError("this network has no reach head (oracle variant)")
        return (self.q_head if head == "q" else self.reach_head)[0]  # type: ignore[index,return-value]

    # The first layer of each head acts on [obs, goal]: W [obs | goal] x = W_obs obs + W_goal goal.
    # Projecting each distinct panorama once and adding projections per row is the same function,
    # with one 4096-wide product per distinct panorama instead of one 8192-wide product per batch
    # row; the target network's projections of every cell are cached between hard updates.
    def project_obs(self, features: torch.Tensor, head: str = "q") -> torch.Tensor:
        """A head's first-layer observation part for (N, 4096) panorama features."""
        return self._first(head).obs(features)

    def project_goal(self, features: torch.Tensor, head: str = "q") -> torch.Tensor:
        """A head's first-layer goal part (with the bias) for (N, 4096) panorama features."""
        return self._first(head).goal(features)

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
