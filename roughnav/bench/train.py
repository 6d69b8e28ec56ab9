"""``roughnav bench train``: our controller's update speed and replay memory against SB3's.

Both sides use the same per-view encoder with the same precision settings (channels_last,
bf16 autocast; the heads' first layer in bf16 products), the paper's 8192 -> 1024 -> 4 head and
batch 128, on the same maze. Ours: index replay, each distinct panorama of a batch encoded once
and projected once through the half of the heads' first layers it is used for, the target's
projections of every cell cached between hard target updates, fused Adam. SB3: DQN with a Dict
replay buffer on the goal-conditioned env.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from roughnav.maze import generate_maze

BATCH = 128


def _fill_index_replay(maze: Any, n: int, rng: np.random.Generator) -> Any:
    from roughnav.learned.controller import IndexReplay

    replay = IndexReplay(n)
    cells = maze.free_cells
    for _ in range(n):
        i = int(rng.integers(len(cells)))
        a = int(rng.integers(4))
        j = int(maze.cell_index[maze.step(tuple(cells[i]), a)])
        goal = j if rng.random() < 0.3 else int(rng.integers(len(cells)))
        replay.add(0, i, a, j, goal)
    return replay


def ours_stepper(size: int) -> tuple[Callable[[int], None], dict[str, float]]:
    """Runs n of our training steps on a maze (index replay filled); its static figures."""
    from roughnav.learned.controller import CONTROLLER_CONFIGS, GoalQNetwork, with_changes
    from roughnav.learned.controller.train import TargetProjector, _Features, index_batch_loss
    from roughnav.sim import default_cache

    maze = generate_maze(size, 0)
    panoramas = default_cache().get(maze)
    config = with_changes(CONTROLLER_CONFIGS["quick"], batch_size=BATCH)
    rng = np.random.default_rng(0)
    replay = _fill_index_replay(maze, 5_000, rng)
    torch.manual_seed(0)
    network = GoalQNetwork()
    target = copy.deepcopy(network)
    optimiser = torch.optim.Adam(network.parameters(), lr=1e-3, fused=True)
    features = _Features([panoramas], [None])
    target_q = TargetProjector(target, features)
    n = len(panoramas)
    target_q.rebuild(np.stack([np.zeros(n, int), np.arange(n), -np.ones(n, int)], 1))

    def steps(n: int) -> None:
        for _ in range(n):
            batch = replay.sample(BATCH, rng)
            slots = np.full(BATCH, -1)
            loss, _ = index_batch_loss(network, target_q, features, batch, slots, config)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()

    # The work the encoder does per update, in views: ours encodes (with gradients) each
    # distinct observation or goal panorama of the batch once; SB3 encodes every row's
    # observation and goal with gradients and its next observation and goal for the target.
    # A backward pass costs about two forwards, so the ratio of encoder work bounds the
    # speed-up the deduplication can give.
    distinct = np.mean(
        [
            len(np.unique(np.concatenate([b.cell, b.goal_cell])))
            for b in (replay.sample(BATCH, np.random.default_rng(1)) for _ in range(50))
        ]
    )
    ours_work = distinct * 8 * 3
    sb3_work = 2 * BATCH * 8 * 3 + 2 * BATCH * 8
    return steps, {
        "replay_bytes_per_transition": float(replay.bytes_per_transition),
        "distinct_panoramas_per_batch": float(distinct),
        "encoder_work_ratio_sb3_over_ours": sb3_work / ours_work,
    }


def sb3_stepper(size: int) -> tuple[Callable[[int], None], dict[str, float]]:
    """Runs n SB3 DQN gradient steps (one ``train`` call) on the Dict env, same network."""
    from stable_baselines3 import DQN

    from roughnav.baselines.extractor import PanoramaGoalExtractor, bf16_head_layers
    from roughnav.envs import GoalMazeEnv

    env = GoalMazeEnv(maze=generate_maze(size, 0))
    model = DQN(
        "MultiInputPolicy",
        env,
        batch_size=BATCH,
        buffer_size=2_000,
        learning_starts=0,
        policy_kwargs={
            "features_extractor_class": PanoramaGoalExtractor,
            "net_arch": [1024],
        },
        seed=0,
        device="cpu",
    )
    bf16_head_layers(model.policy)  # the same head precision as ours
    model.learn(total_timesteps=600)  # fills the buffer with real transitions
    buffer = model.replay_buffer
    stored = sum(a.nbytes for a in buffer.observations.values())
    stored += sum(a.nbytes for a in buffer.next_observations.values())
    stored += buffer.actions.nbytes + buffer.rewards.nbytes + buffer.dones.nbytes

    def steps(n: int) -> None:
        model.train(gradient_steps=n, batch_size=BATCH)

    return steps, {"sb3_replay_bytes_per_transition": stored / buffer.buffer_size}


def _rate(steps: Callable[[int], None], updates: int) -> float:
    start = time.perf_counter()
    steps(updates)
    return updates / (time.perf_counter() - start)


def compare_updates(size: int, rounds: int, updates: int, warmup: int = 50) -> dict[str, float]:
    """Ours against SB3 on one maze, timed in alternating rounds; medians over the rounds.

    This machine's speed drifts by 10-30% over minutes, so each round times ours and then SB3
    back to back and the speed-up is the median of the per-round ratios. Each side's first
    two updates of a round are not timed: right after the other side's round its memory and
    caches are cold (SB3 frees hundreds of MB a round), which no single training run sees.
    """
    ours, ours_info = ours_stepper(size)
    sb3, sb3_info = sb3_stepper(size)
    # Warm-up, the same count for both: oneDNN compiles a bf16 product kernel per new row
    # count, and ours varies with the batch's distinct panoramas (about 55-80 on 13x13), so
    # its first 25-50 updates run slower (measured: the gradient product 7.4 ms, then 2.0).
    # Steady state is what a training run of thousands of updates sees.
    ours(warmup)
    sb3(warmup)
    pairs = []
    for _ in range(rounds):
        ours(2)
        mine = _rate(ours, updates)
        sb3(2)
        theirs = _rate(sb3, max(2, updates // 4))
        pairs.append((mine, theirs))
    mine_rates, sb3_rates = zip(*pairs, strict=True)
    return {
        "updates_per_s": float(np.median(mine_rates)),
        "sb3_updates_per_s": float(np.median(sb3_rates)),
        "speedup_vs_sb3": float(np.median([m / t for m, t in pairs])),
        "speedup_vs_sb3_min": float(min(m / t for m, t in pairs)),
        **ours_info,
        **sb3_info,
    }


def cvae_epoch_seconds(fraction: float) -> dict[str, float]:
    """Seconds for one CVAE epoch over 22,000 views at batch 8 (timed on a fraction if < 1)."""
    from dataclasses import replace

    from roughnav.learned.cvae import CVAE_CONFIGS, collect_views, train_cvae
    from roughnav.learned.entry import CVAE_DATA_MAZES

    dataset = collect_views(CVAE_DATA_MAZES, 22_000, seed=0)
    per_epoch = int(np.ceil(len(dataset) / 8))
    updates = max(10, int(per_epoch * fraction))
    config = replace(CVAE_CONFIGS["paper"], epochs=1, max_updates=updates)
    start = time.perf_counter()
    train_cvae(dataset, config)
    elapsed = time.perf_counter() - start
    return {
        "cvae_epoch_s": elapsed * per_epoch / updates,
        "cvae_epoch_timed_fraction": updates / per_epoch,
    }


def bench_train(quick: bool = False) -> dict[str, Any]:
    """All keys of the training benchmark (13x13, and the ratio on 21x21)."""
    torch.set_num_threads(2)
    rounds, updates, warmup = (2, 8, 5) if quick else (5, 16, 50)
    result: dict[str, Any] = {}
    for size, suffix in ((13, ""), (21, "_21")):
        r = compare_updates(size, rounds, updates, warmup)
        if not suffix:
            result.update(r)
        for key in ("updates_per_s", "sb3_updates_per_s", "speedup_vs_sb3", "speedup_vs_sb3_min"):
            result[f"{key}{suffix}"] = r[key]
        result[f"encoder_work_ratio{suffix}"] = r["encoder_work_ratio_sb3_over_ours"]
    result["replay_fraction_of_sb3"] = (
        result["replay_bytes_per_transition"] / result["sb3_replay_bytes_per_transition"]
    )
    result.update(cvae_epoch_seconds(0.1 if quick else 1.0))
    result = {k: round(float(v), 4) for k, v in result.items()}
    result["targets"] = {
        "speedup_vs_sb3": {"target": ">= 5", "met": result["speedup_vs_sb3"] >= 5},
        "replay_fraction_of_sb3": {
            "target": "< 0.01",
            "met": result["replay_fraction_of_sb3"] < 0.01,
        },
    }
    return result
