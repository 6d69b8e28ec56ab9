"""Map Planner's settings: the UVFA trained with HER and the landmark planner
(docs/field-notes.md)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from roughnav.configdict import config_from_dict, config_to_dict
from roughnav.env_kind import EnvKind, check_env
from roughnav.errors import RoughnavError


@dataclass(frozen=True)
class MapPlannerConfig:
    """Every hyperparameter of Map Planner: training, landmarks and planning."""

    env: str = EnvKind.DISCRETE.value
    """discrete (tile moves) or continuous (acceleration actions)."""
    total_steps: int = 30_000
    """Env steps of training."""
    episode_length: int = 50
    """Steps per training episode (random start and goal anywhere in the maze)."""
    switch_every: int = 100
    """Multi-maze training: episodes before the next maze (Appendix A)."""
    hidden: tuple[int, ...] = (256, 256, 256)
    """UVFA hidden layers over [state, goal]."""
    lr: float = 1e-3
    batch_size: int = 256
    gamma: float = 0.98
    """Discount; targets are clipped to [-1/(1-gamma), 0]."""
    her_k: int = 4
    """HER 'future' relabelling: k relabelled goals per real one (proportion k/(k+1))."""
    learning_starts: int = 1_000
    update_every: int = 1
    """Env steps per gradient update."""
    tau: float = 0.05
    """Soft target update per gradient update."""
    buffer_episodes: int = 2_000
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    epsilon_decay_steps: int = 10_000
    threshold: float = 0.5
    """A goal is achieved within this distance (tiles): 0.5 is the same tile; use the reach
    radius (0.3) in the continuous env."""
    # -- planner
    n_landmarks: int = 100
    """Landmarks kept by farthest-point sampling."""
    initial_sample: int = 1_000
    """Achieved goals drawn at random before farthest-point sampling."""
    clip: float = 4.0
    """Edges estimated longer than this many steps are cut (nearest incoming edge kept)."""
    heat: float = 1.0
    """Softmax temperature of the subgoal draw, in steps."""
    iterations: int = 20
    """Value-iteration rounds."""
    goal_near: float = 5.0
    """Head straight for the goal when it is estimated within this many steps."""
    seed_states: int = 50
    """Unseen mazes: true states of the new maze that seed the landmark buffer (the paper)."""
    pool_size: int = 2_000
    """Achieved goals of each training maze kept in the checkpoint for landmarks."""
    seed: int = 0

    def __post_init__(self) -> None:
        check_env(self.env)
        for name in ("total_steps", "episode_length", "batch_size", "n_landmarks", "iterations"):
            if getattr(self, name) < 1:
                raise RoughnavError(f"map-planner config {name} must be positive")
        if not 0 < self.gamma < 1:
            raise RoughnavError(f"map-planner config gamma {self.gamma} must be in (0, 1)")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists) for checkpoints and tracking."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MapPlannerConfig:
        """Inverse of to_dict; unknown keys are an error."""
        return config_from_dict(cls, d, "map-planner")


MAP_PLANNER_CONFIGS: dict[str, MapPlannerConfig] = {
    "smoke": MapPlannerConfig(
        total_steps=600,
        learning_starts=100,
        batch_size=64,
        epsilon_decay_steps=400,
        n_landmarks=20,
        initial_sample=200,
        episode_length=20,
    ),
    "quick": MapPlannerConfig(),
    "continuous-quick": MapPlannerConfig(
        env=EnvKind.CONTINUOUS.value,
        total_steps=40_000,
        episode_length=100,
        threshold=0.3,
        clip=15.0,
        goal_near=15.0,
        heat=3.0,
    ),
    "paper": MapPlannerConfig(
        total_steps=1_000_000,
        buffer_episodes=20_000,
        epsilon_decay_steps=200_000,
        n_landmarks=200,
        initial_sample=2_000,
    ),
}


def map_planner_config(name: str, **changes: Any) -> MapPlannerConfig:
    """A named config with changes applied."""
    if name not in MAP_PLANNER_CONFIGS:
        allowed = ", ".join(MAP_PLANNER_CONFIGS)
        raise RoughnavError(f"unknown map-planner config {name!r}: use one of {allowed}")
    return replace(MAP_PLANNER_CONFIGS[name], **changes)
