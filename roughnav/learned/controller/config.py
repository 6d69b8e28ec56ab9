"""Controller hyperparameters and their named configs (paper Appendix D vs the authors' code)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from roughnav.configdict import config_from_dict, config_to_dict
from roughnav.errors import RoughnavError
from roughnav.learned.precision import check_precision

POOL_SOURCES = ("cvae", "retrieval")
"""Where the relabel pool's goal panoramas come from (``ControllerConfig.pool_source``)."""


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a controller training run."""

    pred: bool = False
    """Train the reach head too (the 'pred' variant)."""
    total_steps: int = 1_000_000
    """Env steps."""
    learning_starts: int = 1_000
    """Env steps before the first update."""
    update_every: int = 10
    """Env steps per update."""
    batch_size: int = 128
    """Transitions per update."""
    lr: float = 1e-4
    """Adam learning rate."""
    gamma: float = 0.99
    """Discount."""
    target_update: str = "soft"
    """soft (tau every update) or hard (copy every target_period env steps)."""
    tau: float = 0.05
    """Soft target update rate."""
    target_period: int = 1_000
    """Hard target update period, in env steps."""
    buffer_size: int = 100_000
    """Replay capacity, in transitions."""
    eps_start: float = 1.0
    """Initial exploration rate."""
    eps_end: float = 0.01
    """Final exploration rate."""
    eps_fraction: float = 0.5
    """Fraction of total_steps over which epsilon decays linearly."""
    episode_length: int = 100
    """Env steps per training episode (a local task ends early at its goal)."""
    goal_distance: int = 1
    """Goals are drawn at true distance 1..goal_distance from the start."""
    relabel_proportion: float = 0.5
    """Proportion p of sampled goals replaced by a generated panorama of the goal's patch."""
    pool_noise: float = 0.0
    """Relabel pool from noisy patches (beyond the paper): each patch entry is
    flipped with this probability before the CVAE generates the pool (0 = exact patches)."""
    pool_source: str = "cvae"
    """Where relabel goals come from: cvae (the paper: the CVAE decodes each cell's patch) or
    retrieval (beyond the paper: the true view of another maze's cell whose rough-map
    window matches, as ``landmarks: retrieval`` draws them when navigating), so the controller
    and its reach head train on the kind of goal image they are later given."""
    pool_retrieval_radius: int = 2
    """pool_source retrieval: window half-size (2 = 5x5, the improved profiles' landmarks)."""
    pool_retrieval_temperature: float = 2.0
    """pool_source retrieval: draw temperature (as the improved profiles' landmarks)."""
    hindsight: float = 0.0
    """Hindsight relabelling (beyond the paper): this proportion of sampled transitions gets
    the tile the step reached as its goal, reward 0 and done (0 = the paper). Discrete env:
    the cell a move entered; continuous env: the tile whose centre a step arrived within
    ``reach_radius`` of (other steps are left alone)."""
    pool_size: int = 4
    """Generated panoramas kept per cell for relabelling."""
    pool_refresh: int = 10_000
    """Env steps between regenerations of the pool."""
    eval_every: int = 5_000
    """Env steps between one-step evaluations (the training curve)."""
    eval_tasks: int = 50
    """Fixed one-step tasks per evaluation."""
    loss: str = "huber"
    """TD loss: huber or mse."""
    reach_weight: float = 1.0
    """Weight of the reach head's cross-entropy (pred)."""
    switch_every: int = 100
    """Multi-maze training: episodes per maze before switching (Appendix A)."""
    precision: str = "auto"
    """auto | float32 | bfloat16: bf16 products (encoder autocast, heads' first layers) only
    where the CPU runs bf16 natively under auto (``roughnav.learned.precision``)."""
    seed: int = 0
    """Seed of initialisation, exploration, sampling and relabelling."""
    reach_radius: float = 0.3
    """Continuous env: goal reached within this many tiles of its centre."""

    def __post_init__(self) -> None:
        check_precision(self.precision)
        if self.pool_source not in POOL_SOURCES:
            allowed = ", ".join(POOL_SOURCES)
            raise RoughnavError(f"unknown pool_source {self.pool_source!r}: use one of {allowed}")

    def epsilon(self, step: int) -> float:
        """Linear decay from eps_start to eps_end over eps_fraction of the run."""
        span = max(1.0, self.eps_fraction * self.total_steps)
        frac = min(1.0, step / span)
        return self.eps_start + frac * (self.eps_end - self.eps_start)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ControllerConfig:
        """Inverse of to_dict (strict); reads checkpoints written before ``precision``
        replaced ``fast`` (fast=True meant bf16 everywhere; such a network now follows
        ``auto``)."""
        return config_from_dict(cls, d, "controller", retired=("fast",))


CONTROLLER_CONFIGS: dict[str, ControllerConfig] = {
    # Appendix D: 1M steps, update every 10, soft target tau 0.05, memory 100K, gamma 0.99,
    # batch 128, Adam 1e-4.
    "paper": ControllerConfig(),
    # What the authors' code ran (docs/field-notes.md).
    "authors": ControllerConfig(
        lr=1e-3,
        batch_size=64,
        buffer_size=20_000,
        target_update="hard",
        target_period=1_000,
        total_steps=50_000,
        update_every=4,
        eps_fraction=0.5,
        eval_every=2_500,
    ),
    # roughnav's CPU profile: short local episodes, lr 1e-3, hard
    # target every 250 updates, 2 env steps an update; about 10 minutes on 2 cores. (Measured:
    # one-step success 1.0 by 3,000 steps on a 13x13 maze, with or without the reach head.)
    "quick": ControllerConfig(
        lr=1e-3,
        total_steps=4_000,
        learning_starts=500,
        update_every=2,
        target_update="hard",
        target_period=500,
        buffer_size=20_000,
        eps_end=0.05,
        eps_fraction=0.5,
        episode_length=5,
        pool_refresh=2_000,
        eval_every=1_000,
    ),
    # A named instrument, not a profile: the quick config cut to 150 steps on batches of 8
    # (relabel pool of 2, a curve point every 50 steps), seconds on one core. The tests and
    # `roughnav bench bits` train it to check mechanics and bits; its numbers mean nothing.
    "tiny": ControllerConfig(
        lr=1e-3,
        total_steps=150,
        learning_starts=40,
        batch_size=8,
        update_every=2,
        target_update="hard",
        target_period=30,
        buffer_size=20_000,
        eps_end=0.05,
        eps_fraction=0.5,
        episode_length=5,
        pool_refresh=50,
        pool_size=2,
        eval_every=50,
        eval_tasks=6,
        switch_every=3,
        pred=True,
        precision="float32",
    ),
    # Continuous control (Section 5.5): several steps per landmark, pixels in replay. The
    # paper's learning rate (a rate ten times larger let the encoder's conv blocks die),
    # hindsight goals (a random policy rarely ends on its goal's centre, so terminal rewards
    # are rare without them) and a target copied often enough for the value of a landmark
    # several steps away to reach the start within the run.
    "continuous": ControllerConfig(
        lr=1e-4,
        total_steps=20_000,
        learning_starts=1_000,
        update_every=4,
        target_update="hard",
        target_period=500,
        hindsight=0.5,
        buffer_size=20_000,
        eps_end=0.05,
        episode_length=20,
        eval_every=5_000,
        eval_tasks=20,
    ),
}


def with_changes(config: ControllerConfig, **changes: Any) -> ControllerConfig:
    """A copy of a config with changes."""
    return replace(config, **changes)
