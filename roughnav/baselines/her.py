"""The HER baseline: stable-baselines3 DQN with HerReplayBuffer on the goal-conditioned envs.

Observation and goal are panoramas; the features extractor is our controller's per-view
encoder (SB3's NatureCNN needs >= 36x36). Pitfalls measured here: learning_starts
must exceed the episode length; a float ``n_sampled_goal = p / (1 - p)`` gives relabel ratio
p; SB3's DQN is not double DQN. Checkpoints hold the policy's weights and our config only, so
they load without the training env (SB3's own loader needs one for HerReplayBuffer).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from roughnav.baselines.extractor import PanoramaGoalExtractor, bf16_head_layers
from roughnav.baselines.her_resume import model_state, set_model_state
from roughnav.configdict import config_from_dict, config_to_dict
from roughnav.env_kind import EnvKind, check_env
from roughnav.envs import AlternatingGoalEnv, GoalContinuousEnv, GoalMazeEnv, panorama_to_channels
from roughnav.errors import RoughnavError
from roughnav.learned.device import resolve_device
from roughnav.learned.precision import check_precision, resolve_precision
from roughnav.learned.resume import Resume
from roughnav.maze import Maze
from roughnav.sim.settings import check_world, world_record
from roughnav.storage import atomic_torch_save, load_checkpoint, load_state

Progress = Callable[[int, int, dict[str, float]], None]
STRATEGIES = ("future", "final", "episode")


@dataclass(frozen=True)
class HERConfig:
    """SB3 DQN + HER settings (every one reaches SB3 unchanged)."""

    env: str = EnvKind.DISCRETE.value
    total_steps: int = 20_000
    episode_length: int = 50
    """Training episodes: random start and goal anywhere in the maze, this many steps."""
    switch_every: int = 100
    """Multi-maze training: episodes before the next maze."""
    buffer_size: int = 5_000
    """Transitions; about 147 KB each as SB3 stores pixels."""
    batch_size: int = 32
    learning_rate: float = 1e-4
    gamma: float = 0.99
    learning_starts: int = 1_000
    train_freq: int = 4
    gradient_steps: int = 1
    target_update_interval: int = 1_000
    exploration_fraction: float = 0.5
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.05
    n_sampled_goal: float = 4.0
    """HER's k: relabelled goals per real one ('future' with k = 4 is the paper's)."""
    relabel_ratio: float | None = None
    """If set, overrides n_sampled_goal with p / (1 - p): the relabelled fraction p in [0, 1)."""
    goal_selection_strategy: str = "future"
    net_arch: tuple[int, ...] = (1024,)
    reach_radius: float = 0.3
    """continuous env only."""
    log_every: int = 500
    seed: int = 0
    precision: str = "auto"
    """auto | float32 | bfloat16 for the encoder and the Q-nets' first layers (bf16 only where
    the CPU runs it natively under auto; ``roughnav.learned.precision``)."""

    def __post_init__(self) -> None:
        check_precision(self.precision)
        check_env(self.env)
        if self.goal_selection_strategy not in STRATEGIES:
            raise RoughnavError(
                f"unknown goal_selection_strategy {self.goal_selection_strategy!r}: "
                f"use one of {', '.join(STRATEGIES)}"
            )
        if self.relabel_ratio is not None and not 0 <= self.relabel_ratio < 1:
            raise RoughnavError(f"relabel_ratio {self.relabel_ratio} must be in [0, 1)")
        if self.learning_starts <= self.episode_length:
            raise RoughnavError(
                f"learning_starts ({self.learning_starts}) must exceed episode_length "
                f"({self.episode_length}): SB3's HER samples whole episodes"
            )

    @property
    def k(self) -> float:
        """The n_sampled_goal handed to SB3."""
        if self.relabel_ratio is not None:
            return self.relabel_ratio / (1.0 - self.relabel_ratio)
        return self.n_sampled_goal

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for checkpoints and tracking."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HERConfig:
        """Inverse of to_dict; unknown keys are an error."""
        return config_from_dict(cls, d, "HER")


HER_CONFIGS: dict[str, HERConfig] = {
    # Tests and the smoke study: a batch of 8 (an SB3 update of 32 eight-view panoramas took
    # 1.07 s with the AVX2-only branch forced; the smoke run's 26 updates were 28 of its 37 s).
    "smoke": HERConfig(
        total_steps=150,
        episode_length=10,
        buffer_size=300,
        batch_size=8,
        learning_starts=50,
        target_update_interval=50,
        log_every=50,
    ),
    "quick": HERConfig(),
    "continuous-quick": HERConfig(
        env=EnvKind.CONTINUOUS.value, total_steps=10_000, episode_length=100, learning_starts=1_000
    ),
    "paper": HERConfig(
        total_steps=1_000_000,
        buffer_size=100_000,
        batch_size=128,
        train_freq=10,
        exploration_fraction=0.2,
        target_update_interval=10_000,
    ),
}


def her_config(name: str, **changes: Any) -> HERConfig:
    """A named HER config with changes applied."""
    if name not in HER_CONFIGS:
        raise RoughnavError(f"unknown HER config {name!r}: use one of {', '.join(HER_CONFIGS)}")
    return replace(HER_CONFIGS[name], **changes)


def _goal_env(maze: Maze, config: HERConfig) -> Any:
    if config.env == EnvKind.CONTINUOUS:
        return GoalContinuousEnv(
            maze=maze, max_steps=config.episode_length, reach_radius=config.reach_radius
        )
    return GoalMazeEnv(maze=maze, max_steps=config.episode_length)


def quiet_logger() -> Any:
    """An SB3 logger with no outputs: the values SB3 records, no folder, no stdout."""
    from stable_baselines3.common.logger import Logger

    return Logger(folder=None, output_formats=[])


def _policy_kwargs(config: HERConfig, precision: str) -> dict[str, Any]:
    return {
        "features_extractor_class": PanoramaGoalExtractor,
        "features_extractor_kwargs": {"precision": precision},
        "net_arch": list(config.net_arch),
    }


def _set_head_precision(policy: Any, precision: str) -> Any:
    return bf16_head_layers(policy) if precision == "bfloat16" else policy


def make_her_model(
    mazes: Sequence[Maze], config: HERConfig, env: Any = None, device: str | None = None
) -> Any:
    """The SB3 DQN with HerReplayBuffer on the mazes' goal env (alternating if several), on
    ``device`` (default: the run's, ``roughnav.learned.device``) through SB3's own ``device``."""
    from stable_baselines3 import DQN, HerReplayBuffer

    where = resolve_device(device)
    precision = resolve_precision(config.precision, device=where)
    if env is None:
        envs = [_goal_env(m, config) for m in mazes]
        env = envs[0] if len(envs) == 1 else AlternatingGoalEnv(envs, config.switch_every)
    model = DQN(
        "MultiInputPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": config.k,
            "goal_selection_strategy": config.goal_selection_strategy,
        },
        policy_kwargs=_policy_kwargs(config, precision),
        seed=config.seed,
        device=where,
    )
    model.set_logger(quiet_logger())  # SB3 would make an empty /tmp/SB3-* folder per run
    _set_head_precision(model.policy, precision)
    return model


@dataclass
class HERTrainResult:
    """The trained policy, its config and its training curve."""

    policy: Any
    config: HERConfig
    history: list[dict[str, float]]
    mazes: list[str]
    precision: str = "float32"
    """The precision the run used (``config.precision`` resolved on its device)."""
    resumed_from: int = 0
    """The step a resumed run took up its saved state at (0: it ran from the start)."""
    device: str = "cpu"
    """The device the policy is on (``cpu`` or ``cuda:N``)."""


def train_her(
    mazes: Sequence[Maze],
    config: HERConfig,
    progress: Progress | None = None,
    resume: Resume | None = None,
    device: str | None = None,
) -> HERTrainResult:
    """Train SB3 DQN + HER; the curve logs success_rate, epsilon and the TD loss.

    With ``resume`` the whole training state is written to its file every ``resume.every_s``
    seconds at a rollout's start, and a run that finds the file takes up where it stopped
    with the bits an uninterrupted run gives (``her_resume``; the continuous env's sphere by
    its position and velocity); the file is removed at the end.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    where = resolve_device(device)
    model = make_her_model(mazes, config, device=where)
    precision = resolve_precision(config.precision, device=where)
    history: list[dict[str, float]] = []
    tick = max(1, config.total_steps // 200)
    identity = {
        "trainer": "sb3-dqn-her",
        "config": config.to_dict(),
        "mazes": [m.digest for m in mazes],
        "precision": precision,
        "device": where.partition(":")[0],
    }
    saved = resume.load(identity) if resume is not None else None
    resumed_from = 0
    if saved is not None:
        set_model_state(model, saved["model"])
        history.extend(saved["history"])
        resumed_from = int(model.num_timesteps)

    class _Curve(BaseCallback):
        def _on_rollout_start(self) -> None:
            # Here the previous rollout's gradient steps are done and no action is drawn.
            if resume is not None and resume.due():
                resume.save(identity, {"model": model_state(self.model), "history": history})

        def _on_step(self) -> bool:
            step = self.num_timesteps
            if step % config.log_every == 0 or step == config.total_steps:
                buffer = self.model.ep_success_buffer
                loss = self.model.logger.name_to_value.get("train/loss", float("nan"))
                row = {
                    "step": float(step),
                    "success_rate": float(np.mean(buffer)) if buffer else 0.0,
                    "epsilon": float(self.model.exploration_rate),
                    "loss": float(loss),
                }
                history.append(row)
                if progress is not None:
                    progress(step, config.total_steps, row)
            elif progress is not None and step % tick == 0:
                progress(step, config.total_steps, {})
            return True

    model.learn(
        total_timesteps=config.total_steps - resumed_from,
        callback=_Curve(),
        reset_num_timesteps=saved is None,
    )
    model.get_env().close()
    if resume is not None:
        resume.clear()
    return HERTrainResult(
        model.policy,
        config,
        history,
        [m.name for m in mazes],
        precision,
        resumed_from,
        where,
    )


def _spaces(resolution: int) -> tuple[spaces.Dict, spaces.Discrete]:
    image = spaces.Box(0, 255, (24, resolution, resolution), np.uint8)
    names = ("observation", "achieved_goal", "desired_goal")
    return spaces.Dict({k: image for k in names}), spaces.Discrete(4)


def save_her(result: HERTrainResult, path: str | os.PathLike[str]) -> Path:
    """Policy weights + config (+ curve), loadable without any env; atomic."""
    resolution = int(result.policy.observation_space["observation"].shape[-1])
    return atomic_torch_save(
        {
            "kind": "her",
            "state_dict": result.policy.state_dict(),
            "config": result.config.to_dict(),
            "resolution": resolution,
            "history": result.history,
            "mazes": result.mazes,
            "render": world_record(),
        },
        path,
    )


def load_her(
    path: str | os.PathLike[str], precision: str | None = None, device: str | None = None
) -> HERTrainResult:
    """Rebuild the SB3 policy from a checkpoint written by save_her (no env needed) on
    ``device`` (default: the run's); runs at ``precision`` if given, else at the checkpoint
    config's, resolved on that device."""
    from stable_baselines3.dqn.policies import MultiInputPolicy

    data = load_checkpoint(
        path, "her", "HER", ("config", "resolution", "state_dict", "history", "mazes")
    )
    check_world(data.get("render"), f"HER checkpoint {path}")
    config = HERConfig.from_dict(data["config"])
    observation_space, action_space = _spaces(int(data["resolution"]))
    where = resolve_device(device)
    precision = resolve_precision(precision or config.precision, device=where)
    policy = MultiInputPolicy(
        observation_space,
        action_space,
        lr_schedule=lambda _: config.learning_rate,
        **_policy_kwargs(config, precision),
    )
    load_state(policy, data["state_dict"], path, "HER")
    _set_head_precision(policy, precision)
    policy.to(where).set_training_mode(False)
    history, mazes = data["history"], list(data["mazes"])
    return HERTrainResult(policy, config, history, mazes, precision, device=where)


class HERController:
    """A LocalController over an SB3 DQN policy: greedy, or epsilon-greedy if asked."""

    def __init__(self, policy: Any, epsilon: float = 0.0, seed: int = 0) -> None:
        self.policy, self.epsilon, self.seed = policy, float(epsilon), seed
        self._streams: dict[int, np.random.Generator] = {}

    def act(self, observations: np.ndarray, goals: np.ndarray, keys: list[int]) -> np.ndarray:
        """Greedy actions of the Q-network, replaced at random with probability epsilon."""
        obs = panorama_to_channels(observations)
        batch = {
            "observation": obs,
            "achieved_goal": obs,
            "desired_goal": panorama_to_channels(goals),
        }
        with torch.no_grad():
            actions, _ = self.policy.predict(batch, deterministic=True)
        actions = np.asarray(actions, dtype=np.int64).reshape(len(keys))
        if self.epsilon > 0:
            for i, key in enumerate(keys):
                if key not in self._streams:
                    self._streams[key] = np.random.default_rng([self.seed, key])
                stream = self._streams[key]
                if stream.random() < self.epsilon:
                    actions[i] = stream.integers(4)
        return actions

    def reach_probability(
        self, observations: np.ndarray, goals: np.ndarray, keys: list[int]
    ) -> None:
        """No reach head."""
        return None
