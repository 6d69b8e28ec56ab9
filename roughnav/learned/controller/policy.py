"""The trained controller as the navigator's LocalController, and its checkpoints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from roughnav.learned.controller.config import ControllerConfig
from roughnav.learned.controller.network import GoalQNetwork
from roughnav.learned.controller.train import ControllerTrainResult
from roughnav.learned.device import resolve_device
from roughnav.learned.precision import resolve_precision
from roughnav.sim.settings import check_world, world_record
from roughnav.storage import atomic_torch_save, load_checkpoint, load_state


def _distinct(panoramas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct panoramas (by bytes) and each row's index among them."""
    index: dict[bytes, int] = {}
    rows = np.empty(len(panoramas), dtype=np.int64)
    keep = []
    for i, pano in enumerate(panoramas):
        key = np.ascontiguousarray(pano).tobytes()
        if key not in index:
            index[key] = len(keep)
            keep.append(i)
        rows[i] = index[key]
    return panoramas[keep], rows


class DQNController:
    """Greedy actions from the Q-network; reach probabilities from the pred head.

    Each batch encodes its distinct panoramas once (lockstep evaluation repeats goals and
    observations a lot), then runs only the heads per row.
    """

    def __init__(self, network: GoalQNetwork) -> None:
        self.network = network.eval()

    @property
    def has_reach_head(self) -> bool:
        """Whether this is the pred variant."""
        return self.network.reach_head is not None

    def _features(self, observations: np.ndarray, goals: np.ndarray) -> tuple[torch.Tensor, ...]:
        both = np.concatenate([observations, goals])
        images, rows = _distinct(both)
        feats = self.network.encode(images)[torch.as_tensor(rows, device=self.network.device)]
        return feats[: len(observations)], feats[len(observations) :]

    @torch.no_grad()
    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """argmax_a Q(o, a, g) per row."""
        f_obs, f_goal = self._features(observations, goals)
        return self.network.q_values(f_obs, f_goal).argmax(dim=1).cpu().numpy()

    @torch.no_grad()
    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> np.ndarray | None:
        """P(observation is the goal) from the pred head, or None for the oracle variant."""
        if not self.has_reach_head:
            return None
        f_obs, f_goal = self._features(observations, goals)
        return self.network.reach_logits(f_obs, f_goal)[:, 1].exp().cpu().numpy()


def save_controller(result: ControllerTrainResult, path: str | os.PathLike[str]) -> Path:
    """A checkpoint carrying the config, training mazes and curves, written atomically."""
    return atomic_torch_save(
        {
            "kind": "controller",
            "state_dict": result.network.state_dict(),
            "config": result.config.to_dict(),
            "mazes": list(result.maze_specs),
            "history": result.history,
            "render": world_record(),
        },
        path,
    )


def load_controller(
    path: str | os.PathLike[str], precision: str | None = None, device: str | None = None
) -> ControllerTrainResult:
    """Load a checkpoint written by save_controller onto ``device`` (default: the run's,
    ``roughnav.learned.device``); the network runs at ``precision`` if given, else at the
    config's, resolved on that device."""
    data = load_checkpoint(
        path, "controller", "controller", ("config", "state_dict", "mazes", "history")
    )
    check_world(data.get("render"), f"controller checkpoint {path}")
    config = ControllerConfig.from_dict(data["config"])
    where = resolve_device(device)
    chosen = resolve_precision(precision or config.precision, device=where)
    network = GoalQNetwork(pred=config.pred, precision=chosen)
    load_state(network, data["state_dict"], path, "controller")
    network.to(where).eval()
    return ControllerTrainResult(
        network=network,
        config=config,
        maze_specs=tuple(data["mazes"]),
        history=list(data["history"]),
        precision=chosen,
        device=where,
    )
