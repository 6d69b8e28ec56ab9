"""``roughnav bench train``: our controller's update speed and replay memory against SB3's.

Our side trains exactly as a named config trains (``quick`` and ``paper``): the same
``Learner`` update as ``train_controller``, batch 128, relabelling at the config's proportion
(0.5) from a generated pool, deterministic kernels, the configured optimiser and target update
(``quick``: a hard copy every 250 updates, the target cache rebuilt after each copy, inside the
timing; ``paper``: soft updates, so the target encodes every batch), at the precision chosen
for this CPU (``roughnav.learned.precision``). The replay is filled by random-policy local
tasks on the same env the training loop uses.

SB3 rows, DQN + ``HerReplayBuffer`` on the goal-conditioned Dict env with our per-view
extractor and the same 8192 -> 1024 -> 4 head, relabel ratio 0.5 ('future', k = 1):
(a) ``sb3``: as a user would run it: SB3's defaults, float32; (b) ``sb3_same_precision``: at
our precision (encoder autocast and bf16 heads where bf16 is native; the same as (a) on a
float32 machine, so not run twice). Both: batch 128 and a 5,000-transition buffer (SB3's
default million would be ~147 GB of pixels). Rows are timed in alternating rounds, because
this machine's speed drifts by 10-30% over minutes; a speed-up is the median of per-round
ratios.

The goal pool comes from an untrained ``default`` CVAE, the CVAE the studies train: what sets
the work of an update is how many distinct panoramas a batch names (its keys), not what the
pixels show. The ``default`` CVAE decodes at z = 0, so its pool holds one panorama per cell
(``generate_pool``); a generator sampling z (the paper's) would add up to ``pool_size``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from roughnav.maze import generate_maze


@dataclass
class Stepper:
    """Runs n training steps when called; ``module`` is what they train (for its digest)."""

    run: Callable[[int], None]
    module: torch.nn.Module

    def __call__(self, n: int) -> None:
        """Run n steps."""
        self.run(n)


BATCH = 128
RELABEL = 0.5
FILL = 5_000
FILL_FRAMES = 2_000  # the continuous env renders each frame (about 150-400 a second)


def _random_tasks(env: Any, memory: Any, maze: Any, config: Any, rng: np.random.Generator) -> Any:
    """A training loop's memory filled to its capacity by random-policy local tasks on env."""
    from roughnav.learned.controller.train import TaskSampler

    sampler = TaskSampler(maze, config.goal_distance)
    cells = maze.free_cells
    while len(memory.replay) < memory.replay.capacity:
        start, goal = sampler.sample(rng)
        obs, info = env.reset(options={"start": tuple(cells[start]), "goal": tuple(cells[goal])})
        memory.begin(obs, info)
        while True:
            action = int(rng.integers(4))
            obs, _, terminated, truncated, info = env.step(action)
            memory.add(0, action, obs, info, goal, terminated)
            if terminated or truncated:
                break
    return memory


def _random_memory(maze: Any, config: Any, rng: np.random.Generator) -> Any:
    """The training loop's cell memory, filled by random-policy local tasks."""
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.learned.controller.train import CellMemory
    from roughnav.sim import default_cache

    panoramas = default_cache().get(maze)
    env = DiscreteMazeEnv(maze=maze, panoramas=panoramas, max_steps=config.episode_length)
    return _random_tasks(env, CellMemory(FILL), maze, config, rng)


def _random_frames(maze: Any, config: Any, rng: np.random.Generator) -> Any:
    """The continuous training loop's frame memory, filled by random-policy local tasks."""
    from roughnav.envs import ContinuousMazeEnv
    from roughnav.learned.controller.train import FrameMemory

    env = ContinuousMazeEnv(
        maze=maze, max_steps=config.episode_length, reach_radius=config.reach_radius
    )
    memory = FrameMemory(FILL_FRAMES, env.panoramas.shape[1:])
    return _random_tasks(env, memory, maze, config, rng)


def ours_stepper(
    size: int, config_name: str, precision: str, device: str = "cpu", compiled: bool = False
) -> tuple[Stepper, dict]:
    """Runs n of our updates as ``config_name`` trains them on ``device`` (``compiled``: the
    encoders under ``torch.compile``); its static figures."""
    from roughnav.learned.controller import CONTROLLER_CONFIGS, generate_pool, with_changes
    from roughnav.learned.controller.batches import Learner, PanoramaSource, decode_codes
    from roughnav.learned.cvae import CVAE, CVAE_CONFIGS, CVAEGenerator
    from roughnav.learned.runtime import deterministic_torch
    from roughnav.sim import default_cache

    config = with_changes(
        CONTROLLER_CONFIGS[config_name],
        batch_size=BATCH,
        relabel_proportion=RELABEL,
        precision=precision,
    )
    maze = generate_maze(size, 0)
    rng = np.random.default_rng(0)
    continuous = config_name == "continuous"
    if continuous:  # pixels in replay: observations are frames, not cached panoramas
        memory: Any = _random_frames(maze, config, rng)
    else:
        memory = _random_memory(maze, config, rng)
    torch.manual_seed(0)
    cvae = CVAE_CONFIGS["default"]
    pool = generate_pool(CVAEGenerator(CVAE(cvae.arch), cvae), maze, config.pool_size, seed=0)
    width = pool.shape[1]  # 1: the default CVAE decodes at z = 0 (a deterministic generator)
    frames = {"frames": memory.frames, "frame_serials": memory.frame_serials} if continuous else {}
    source = PanoramaSource([default_cache().get(maze)], [pool], device=device, **frames)
    hindsight = {"hindsight": config.hindsight} if continuous else {}
    learner = Learner(config, source, precision)
    if compiled:  # the network's and the target's encoder: an update's main work
        for network in (learner.network, learner.target):
            network.encoder = torch.compile(network.encoder)
    copy_every = max(1, config.target_period // config.update_every)

    def steps(n: int) -> None:
        with deterministic_torch():
            for _ in range(n):
                learner.update(memory.sample(BATCH, rng, RELABEL, width, **hindsight))
                if config.target_update == "hard" and learner.updates % copy_every == 0:
                    learner.copy_target()
        synchronize(device)

    batches = [memory.sample(BATCH, np.random.default_rng(i), RELABEL, width) for i in range(50)]
    relabelled = np.mean([decode_codes(b.goal)[:, 2] >= 0 for b in batches])
    distinct = float(np.mean([b.distinct(with_next=config.pred) for b in batches]))
    extra = float(np.mean([len(np.setdiff1d(b.next_obs, np.r_[b.obs, b.goal])) for b in batches]))
    if config.target_update == "hard":  # the cache, rebuilt once per copy
        target = len(source.cacheable_codes()) / copy_every
    else:
        target = float(np.mean([len(np.union1d(b.next_obs, b.goal)) for b in batches]))
    # Encoder work in panorama passes (a backward counted as two forwards): ours encodes each
    # distinct observation or goal with gradients, other next observations without, and the
    # target's panoramas; SB3 encodes every row's observation and goal with gradients and its
    # next observation and goal for the target.
    ours_work = 3 * distinct + extra + target
    sb3_work = 3 * 2 * BATCH + 2 * BATCH
    return Stepper(steps, learner.network), {
        "replay_bytes_per_transition": float(memory.replay.bytes_per_transition),
        "distinct_panoramas_per_batch": distinct,
        "relabelled_fraction_of_goals": float(relabelled),
        "pool_panoramas_per_cell": float(width),
        "encoder_work_ratio": sb3_work / ours_work,
    }


def synchronize(device: str) -> None:
    """Wait for a GPU's queued work (a timing must not stop while kernels still run)."""
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def sb3_stepper(size: int, precision: str, device: str = "cpu") -> tuple[Callable, dict]:
    """Runs n SB3 DQN + HER gradient steps (one ``train`` call) at a precision on a device."""
    from stable_baselines3 import DQN, HerReplayBuffer

    from roughnav.baselines.extractor import PanoramaGoalExtractor, bf16_head_layers
    from roughnav.baselines.her import quiet_logger
    from roughnav.envs import GoalMazeEnv

    env = GoalMazeEnv(maze=generate_maze(size, 0), max_steps=10)
    fill = 600
    model = DQN(
        "MultiInputPolicy",
        env,
        batch_size=BATCH,
        buffer_size=FILL,
        learning_starts=fill + 1,  # fill with real transitions, no updates yet
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": RELABEL / (1 - RELABEL),
            "goal_selection_strategy": "future",
        },
        policy_kwargs={
            "features_extractor_class": PanoramaGoalExtractor,
            "features_extractor_kwargs": {"precision": precision},
            "net_arch": [1024],
        },
        seed=0,
        device=device,
    )
    model.set_logger(quiet_logger())
    if precision == "bfloat16":
        bf16_head_layers(model.policy)
    model.learn(total_timesteps=fill)
    buffer = model.replay_buffer
    stored = sum(a.nbytes for a in buffer.observations.values())
    stored += sum(a.nbytes for a in buffer.next_observations.values())
    stored += buffer.actions.nbytes + buffer.rewards.nbytes + buffer.dones.nbytes

    def steps(n: int) -> None:
        model.train(gradient_steps=n, batch_size=BATCH)
        synchronize(device)

    return steps, {"sb3_replay_bytes_per_transition": stored / buffer.buffer_size}


def _rate(steps: Callable[[int], None], updates: int) -> float:
    start = time.perf_counter()
    steps(updates)
    return updates / (time.perf_counter() - start)


def compare_updates(
    size: int, rounds: int, updates: int, warmup: int, precision: str, device: str = "cpu"
) -> dict[str, Any]:
    """Our quick and paper updates against SB3's rows on one maze, in alternating rounds, all
    on ``device``; on a GPU our quick updates on the CPU as well (``cpu_updates_per_s``).

    Each side's first two updates of a round are not timed: right after another side's round
    its memory and caches are cold (SB3 frees hundreds of MB a round), which no single
    training run sees. Everything gets ``warmup`` updates first (oneDNN compiles a bf16 kernel
    per new row count; ours varies with the batch's distinct panoramas).
    """
    sides: dict[str, tuple[Callable, int]] = {}
    info: dict[str, Any] = {}
    for name in ("quick", "paper"):
        step, static = ours_stepper(size, name, precision, device)
        sides[name] = (step, updates)
        info.update({f"{k}_{name}" if name == "paper" else k: v for k, v in static.items()})
    sb3_step, sb3_info = sb3_stepper(size, "float32", device)
    sides["sb3"] = (sb3_step, max(2, updates // 4))
    info.update(sb3_info)
    if precision == "bfloat16":
        same = sb3_stepper(size, precision, device)[0]
        sides["sb3_same_precision"] = (same, max(2, updates // 4))
    if device != "cpu":
        from roughnav.learned.precision import resolve_precision

        sides["cpu"] = (ours_stepper(size, "quick", resolve_precision("auto"))[0], updates)
    for step, _ in sides.values():
        step(warmup)
    rates: dict[str, list[float]] = {name: [] for name in sides}
    for _ in range(rounds):
        for name, (step, n) in sides.items():
            step(2)
            rates[name].append(_rate(step, n))
    out: dict[str, Any] = {
        f"{name}_updates_per_s": float(np.median(r)) for name, r in rates.items()
    }
    out["updates_per_s"] = out.pop("quick_updates_per_s")
    for ours in ("quick", "paper"):
        prefix = "" if ours == "quick" else "paper_"
        for sb3 in [s for s in sides if s.startswith("sb3")]:
            ratios = [m / t for m, t in zip(rates[ours], rates[sb3], strict=True)]
            out[f"{prefix}speedup_vs_{sb3}"] = float(np.median(ratios))
            out[f"{prefix}speedup_vs_{sb3}_min"] = float(min(ratios))
    if "cpu" in rates:
        ratios = [m / c for m, c in zip(rates["quick"], rates["cpu"], strict=True)]
        out["device_speedup_vs_cpu"] = float(np.median(ratios))
    if precision != "bfloat16":  # (b) is (a) on a float32 machine
        out["sb3_same_precision_updates_per_s"] = out["sb3_updates_per_s"]
        out["speedup_vs_sb3_same_precision"] = out["speedup_vs_sb3"]
        out["paper_speedup_vs_sb3_same_precision"] = out["paper_speedup_vs_sb3"]
    return {**out, **info}


def cvae_epoch_seconds(fraction: float, device: str = "cpu") -> dict[str, float]:
    """Seconds for one CVAE epoch over 22,000 views at batch 8 on a device (timed on a
    fraction if < 1)."""
    from dataclasses import replace

    from roughnav.learned.cvae import CVAE_CONFIGS, collect_views, train_cvae
    from roughnav.learned.entry import CVAE_DATA_MAZES

    dataset = collect_views(CVAE_DATA_MAZES, 22_000, seed=0)
    per_epoch = int(np.ceil(len(dataset) / 8))
    updates = max(10, int(per_epoch * fraction))
    config = replace(CVAE_CONFIGS["paper"], epochs=1, max_updates=updates)
    start = time.perf_counter()
    train_cvae(dataset, config, device=device)
    elapsed = time.perf_counter() - start
    return {
        "cvae_epoch_s": elapsed * per_epoch / updates,
        "cvae_epoch_timed_fraction": updates / per_epoch,
    }


def bench_setup(precision: str, device: str | None) -> tuple[str, str]:
    """A training bench's two torch threads, and its device and precision resolved."""
    from roughnav.learned.device import resolve_device
    from roughnav.learned.precision import resolve_precision

    torch.set_num_threads(2)
    where = resolve_device(device)
    return where, resolve_precision(precision, device=where)


def machine_fields(device: str, setting: str, chosen: str) -> dict[str, Any]:
    """What a training bench ran on: the precision asked for and chosen, threads, the
    device, the CPU and whether large tensors sat on huge pages."""
    from roughnav.learned.device import device_info
    from roughnav.learned.huge_pages import huge_pages_state
    from roughnav.learned.precision import probe_cpu

    return {
        "precision_setting": setting,
        "precision": chosen,
        "threads": torch.get_num_threads(),
        **device_info(device),
        **probe_cpu().to_dict(),
        "huge_pages": huge_pages_state(),
    }


def bench_train(
    quick: bool = False, precision: str = "auto", size: int = 13, device: str | None = None
) -> dict[str, Any]:
    """All keys of the training benchmark, with the CPU, the device and the precision chosen."""
    where, chosen = bench_setup(precision, device)
    rounds, updates, warmup = (2, 8, 5) if quick else (5, 16, 50)
    result: dict[str, Any] = compare_updates(size, rounds, updates, warmup, chosen, where)
    result["replay_fraction_of_sb3"] = (
        result["replay_bytes_per_transition"] / result["sb3_replay_bytes_per_transition"]
    )
    result.update(cvae_epoch_seconds(0.1 if quick else 1.0, where))
    result = {k: round(float(v), 4) for k, v in result.items()}
    result.update(
        maze_size=size,
        batch_size=BATCH,
        relabel_proportion=RELABEL,
        **machine_fields(where, precision, chosen),
    )
    result["targets"] = {
        "speedup_vs_sb3": {"target": ">= 3 (stretch 5)", "met": result["speedup_vs_sb3"] >= 3},
        "replay_fraction_of_sb3": {
            "target": "< 0.01",
            "met": result["replay_fraction_of_sb3"] < 0.01,
        },
    }
    return result
