"""Training the goal-conditioned double DQN controller on local tasks (Section 4.2, App. D).

Local tasks: a random start and a goal at true distance 1..k. Multi-maze training alternates
mazes every ``switch_every`` episodes (Appendix A). With proportion p a sampled transition's
true goal panorama is replaced by a generated panorama of the goal cell's patch, from a pool
of generated panoramas per cell, refreshed periodically (Appendix D).

The loop reads top to bottom, like CleanRL's ``dqn.py``: act, store, sample, update, log. The
speed machinery (keys instead of pixels, each distinct panorama encoded once, cached target
projections) is behind ``Learner`` in ``batches.py``; the two envs differ only in their memory
(cell indices, or replay frames) and their one-step evaluation.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from roughnav.env_kind import EnvKind, check_env
from roughnav.envs import ContinuousMazeEnv, DiscreteMazeEnv
from roughnav.learned.controller.batches import KeyBatch, Learner, PanoramaSource, relabel_slots
from roughnav.learned.controller.config import ControllerConfig
from roughnav.learned.controller.network import GoalQNetwork
from roughnav.learned.controller.replay import IndexBatch, IndexReplay, PixelBatch, PixelReplay
from roughnav.learned.controller.resume import Resume, rng_state_of, set_rng_state_of
from roughnav.learned.device import resolve_device
from roughnav.learned.encoder import live_channels
from roughnav.learned.precision import resolve_precision
from roughnav.learned.runtime import deterministic_torch
from roughnav.maze import Maze
from roughnav.roughmap import RoughMap, noisy_patches
from roughnav.sim import default_cache

Progress = Callable[[int, int, dict[str, float]], None]
"""progress(step, total, row): row is the training-curve row at evaluations, else empty."""


def generate_pool(
    generator: Any, maze: Maze, pool_size: int, seed: int, patch_noise: float = 0.0
) -> np.ndarray:
    """(n_cells, k, 8, H, W, 3) generated panoramas of every cell's patch.

    k is ``pool_size`` for a generator that samples z (the paper), and 1 for a deterministic
    one (``generator.deterministic``, e.g. decoding at z = 0) on exact patches: k copies of one
    image would only pretend to be k goals. With ``patch_noise`` each draw's patches have
    their entries flipped with that probability (a noisy relabel pool).
    """
    if hasattr(generator, "excluding"):  # a retrieval index (pool_source: retrieval)
        return _retrieved_pool(generator, maze, pool_size, seed, patch_noise)
    if getattr(generator, "deterministic", False) and patch_noise == 0:
        pool_size = 1
    rough = RoughMap.from_maze(maze)
    cells = maze.free_cells
    exact = rough.patches[cells[:, 0], cells[:, 1]].reshape(len(cells), 9)
    noise_rng = np.random.default_rng([seed, 0x9015E])
    draws = []
    for k in range(pool_size):
        patches = noisy_patches(exact, patch_noise, noise_rng)
        if hasattr(generator, "panoramas"):
            g = torch.Generator().manual_seed(seed * 1_000 + k)
            draws.append(_panoramas_with(generator, patches, g))
        else:
            draws.append(np.stack([generator.panorama(p.reshape(3, 3)) for p in patches]))
    return np.stack(draws, axis=1)


def _retrieved_pool(
    index: Any, maze: Maze, pool_size: int, seed: int, patch_noise: float
) -> np.ndarray:
    """(n_cells, k, 8, H, W, 3) retrieved panoramas of every cell (``pool_source: retrieval``).

    As ``landmarks: retrieval`` draws a landmark while navigating: the index without the maze's
    own cells, each draw from the maze's rough map; with ``patch_noise`` that map first gets
    flip noise at 2 x patch_noise (a window entry wrong with probability patch_noise, as in
    the CVAE's noisy pool).
    """
    from roughnav.roughmap import add_noise

    index = index.excluding(maze)
    exact = RoughMap.from_maze(maze)
    cells = [tuple(int(v) for v in cell) for cell in maze.free_cells]
    draws = []
    for k in range(pool_size):
        rng = np.random.default_rng([seed, k, 0x9E7])
        rough = add_noise(exact, min(1.0, 2 * patch_noise), seed=rng) if patch_noise else exact
        draws.append(np.stack([index.landmark(rough, cell, rng) for cell in cells]))
    return np.stack(draws, axis=1)


def _panoramas_with(generator: Any, patches: np.ndarray, g: torch.Generator) -> np.ndarray:
    try:
        return generator.panoramas(patches, generator=g)
    except TypeError:
        return generator.panoramas(patches)


@dataclass
class TaskSampler:
    """Local tasks in one maze: start uniformly, goal at true distance 1..k."""

    maze: Maze
    max_distance: int

    def __post_init__(self) -> None:
        d = self.maze.distances
        self._pairs = [
            np.flatnonzero((d[i] >= 1) & (d[i] <= self.max_distance)) for i in range(len(d))
        ]

    def sample(self, rng: np.random.Generator) -> tuple[int, int]:
        """(start index, goal index) into the maze's free cells."""
        while True:
            start = int(rng.integers(len(self._pairs)))
            if len(self._pairs[start]):
                return start, int(rng.choice(self._pairs[start]))


def one_step_tasks(maze: Maze, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n fixed (start, adjacent goal) index pairs for the training curve."""
    rng = np.random.default_rng([seed, int(maze.digest[:8], 16)])
    i, j = np.nonzero(maze.distances == 1)
    pick = rng.choice(len(i), size=n, replace=len(i) < n)
    return i[pick], j[pick]


@dataclass
class ControllerTrainResult:
    """The trained network, its config, the training mazes, the curves and the precision."""

    network: GoalQNetwork
    config: ControllerConfig
    maze_specs: tuple[str, ...]
    history: list[dict[str, float]] = field(default_factory=list)
    precision: str = "float32"
    """The precision the run used (``config.precision`` resolved on its device)."""
    resumed_from: int = 0
    """The step a resumed run took up its saved state at (0: it ran from the start)."""
    device: str = "cpu"
    """The device the network is on (``cpu`` or ``cuda:N``)."""


def _greedy_actions(
    network: GoalQNetwork, observations: np.ndarray, goals: np.ndarray
) -> np.ndarray:
    with torch.no_grad():
        return network(observations, goals).argmax(dim=1).cpu().numpy()


class GreedyActor:
    """Greedy actions towards an episode's goal, its features encoded once per network
    version (a goal stays for the whole episode; the network changes at each update): the
    numbers ``network(obs, goal)`` gives, with half the encoder passes between updates."""

    def __init__(self, network: GoalQNetwork) -> None:
        self.network = network
        self._key: tuple[int, int, int] | None = None
        self._goal: torch.Tensor | None = None

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, goal: np.ndarray, key: tuple[int, int, int]) -> int:
        """The greedy action at ``obs`` towards ``goal``; ``key`` (maze, goal cell, updates)
        names the goal's features."""
        if key != self._key:
            self._goal, self._key = self.network.encode(goal[None]), key
        q = self.network.q_values(self.network.encode(obs[None]), self._goal)
        return int(q.argmax(dim=1)[0])


def evaluate_one_step(
    network: GoalQNetwork,
    maze: Maze,
    panoramas: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    goal_views: np.ndarray | None = None,
) -> float:
    """Greedy one-step success on fixed tasks (goal views default to the true panoramas)."""
    views = panoramas[goals] if goal_views is None else goal_views
    actions = _greedy_actions(network, panoramas[starts], views)
    cells = maze.free_cells
    ok = [
        maze.step(tuple(cells[s]), int(a)) == tuple(cells[g])
        for s, a, g in zip(starts, actions, goals, strict=True)
    ]
    return float(np.mean(ok))


def evaluate_landmark_continuous(
    network: GoalQNetwork,
    env: Any,
    tasks: Sequence[tuple[int, int]],
    steps: int,
    goal_views: np.ndarray | None = None,
) -> float:
    """Greedy success at reaching an adjacent landmark within ``steps`` continuous steps."""
    cells = env.maze.free_cells
    wins = 0
    for k, (start, goal) in enumerate(tasks):
        obs, _ = env.reset(options={"start": tuple(cells[start]), "goal": tuple(cells[goal])})
        view = env.goal_panorama if goal_views is None else goal_views[k]
        for _ in range(steps):
            action = int(_greedy_actions(network, obs[None], view[None])[0])
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated:
                wins += 1
                break
            if truncated:
                break
    return wins / max(1, len(tasks))


class CellMemory:
    """Discrete env: transitions as cell indices (``IndexReplay``, 20 bytes each)."""

    frames = None
    frame_serials = None

    def __init__(self, capacity: int) -> None:
        self.replay = IndexReplay(capacity)
        self.cell = 0

    def begin(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.cell = int(info["cell_index"])

    def add(self, maze: int, action: int, obs: np.ndarray, info: dict, goal: int, done: bool):
        nxt = int(info["cell_index"])
        self.replay.add(maze, self.cell, action, nxt, goal)
        self.cell = nxt

    def sample(
        self, n: int, rng: np.random.Generator, p: float, pool: int, hindsight: float = 0.0
    ) -> KeyBatch:
        batch = hindsight_goals(self.replay.sample(n, rng), hindsight, rng)
        return KeyBatch.from_index(batch, relabel_slots(n, p, pool, rng))

    def state_dict(self) -> dict[str, Any]:
        """The replay and the current cell (for resuming training)."""
        return {"replay": self.replay.state_dict(), "cell": self.cell}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
        self.replay.load_state_dict(state["replay"])
        self.cell = int(state["cell"])


def hindsight_goals(batch: IndexBatch, proportion: float, rng: np.random.Generator) -> IndexBatch:
    """A proportion of a batch's moving transitions relabelled with the cell they reached as
    the goal (reward 0, done); a move into a wall is left alone."""
    reached = np.where(batch.next_cell != batch.cell, batch.next_cell, -1)
    return _relabel_reached(batch, reached, proportion, rng)


def hindsight_frames(batch: PixelBatch, proportion: float, rng: np.random.Generator) -> PixelBatch:
    """A proportion of a continuous batch's transitions that arrived within reach of a tile's
    centre relabelled with that tile as the goal (reward 0, done); the rest are left alone."""
    return _relabel_reached(batch, batch.reached_cell, proportion, rng)


def _relabel_reached(
    batch: Any, reached: np.ndarray, proportion: float, rng: np.random.Generator
) -> Any:
    """Rows drawn with this proportion whose ``reached`` cell is >= 0 take it as goal, done."""
    if proportion <= 0:
        return batch
    pick = (rng.random(len(reached)) < proportion) & (reached >= 0)
    goal = np.where(pick, reached, batch.goal_cell)
    done = batch.done | pick
    reward = np.where(done, 0.0, -1.0).astype(np.float32)
    return replace(batch, goal_cell=goal, done=done, reward=reward)


class FrameMemory:
    """Continuous env: rendered frames, stored once each (``PixelReplay``)."""

    def __init__(self, capacity: int, frame_shape: tuple[int, ...]) -> None:
        self.replay = PixelReplay(capacity, frame_shape)
        self.frames = self.replay.frames
        self.frame_serials = self.replay.frame_serials
        self.at = -1
        """The tile whose centre the last frame was within reach of (-1: none)."""

    def begin(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.replay.start_episode(obs)
        self.at = int(info.get("reached_cell", -1))

    def add(self, maze: int, action: int, obs: np.ndarray, info: dict, goal: int, done: bool):
        # A step counts as reaching a tile when it arrives within reach of its centre, not
        # while it stays there (as a discrete move into a wall reaches nothing).
        now = int(info.get("reached_cell", -1))
        self.replay.add(action, obs, maze, goal, done, now if now != self.at else -1)
        self.at = now

    def sample(
        self, n: int, rng: np.random.Generator, p: float, pool: int, hindsight: float = 0.0
    ) -> KeyBatch:
        batch = hindsight_frames(self.replay.sample(n, rng), hindsight, rng)
        return KeyBatch.from_pixels(batch, relabel_slots(n, p, pool, rng))

    def state_dict(self) -> dict[str, Any]:
        """The pixel replay and the tile the last frame is at (for resuming training)."""
        return {"replay": self.replay.state_dict(), "at": self.at}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
        self.replay.load_state_dict(state["replay"])
        self.at = int(state.get("at", -1))


def _make_envs(env: str, mazes: Sequence[Maze], config: ControllerConfig) -> list[Any]:
    if env == EnvKind.CONTINUOUS:
        return [
            ContinuousMazeEnv(
                maze=m, max_steps=config.episode_length, reach_radius=config.reach_radius
            )
            for m in mazes
        ]
    cache = default_cache()
    return [
        DiscreteMazeEnv(maze=m, panoramas=cache.get(m), max_steps=config.episode_length)
        for m in mazes
    ]


def train_controller(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None = None,
    progress: Progress | None = None,
    env: str = EnvKind.DISCRETE.value,
    resume: Resume | None = None,
    device: str | None = None,
) -> ControllerTrainResult:
    """Train on the mazes' discrete (or continuous) env; returns the network and its curves.

    ``device``: auto | cpu | cuda | cuda:N (default: the run's, ``roughnav.learned.device``);
    on a GPU the mazes' panoramas and goal pools live there and batches gather there.

    With ``resume`` the loop's whole state is written to its file every ``resume.every_s``
    seconds, and a run that finds the file takes up where it stopped, giving the bits an
    uninterrupted run gives (the continuous env's sphere by its position and velocity:
    ``MazePhysics.set_state``); the file is removed at the end.
    """
    check_env(env)
    if config.relabel_proportion > 0 and generator is None:
        raise ValueError("relabel_proportion > 0 needs a generator for the relabelled goals")
    with deterministic_torch():
        result = _train(mazes, config, generator, progress, env, resume, device)
    if resume is not None:
        resume.clear()
    return result


def train_controller_continuous(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None = None,
    progress: Progress | None = None,
) -> ControllerTrainResult:
    """Train on the continuous env: pixels in replay, goals reached within a radius."""
    return train_controller(mazes, config, generator, progress, env=EnvKind.CONTINUOUS.value)


def _train(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None,
    progress: Progress | None,
    env_kind: str,
    resume: Resume | None = None,
    device_setting: str | None = None,
) -> ControllerTrainResult:
    device = resolve_device(device_setting)
    precision = resolve_precision(config.precision, device=device)
    rng = np.random.default_rng(config.seed)
    envs = _make_envs(env_kind, mazes, config)
    panoramas = [env.panoramas for env in envs]
    if env_kind == EnvKind.CONTINUOUS:
        memory: Any = FrameMemory(config.buffer_size, panoramas[0].shape[1:])
    else:
        memory = CellMemory(config.buffer_size)
    pools: list[np.ndarray | None] = [None] * len(mazes)
    source = PanoramaSource(
        panoramas, pools, memory.frames, device=device, frame_serials=memory.frame_serials
    )
    learner = Learner(config, source, precision)
    network = learner.network
    actor = GreedyActor(network)
    samplers = [TaskSampler(m, config.goal_distance) for m in mazes]
    eval_sets = [one_step_tasks(m, config.eval_tasks, config.seed) for m in mazes]
    eval_views: list[np.ndarray | None] = [None] * len(mazes)

    pool_round = [0, None]  # the pools' round and the generator's random state before it

    def refresh_pools(round_: int) -> None:
        pool_round[:] = [round_, rng_state_of(generator)]
        for i, maze in enumerate(mazes):
            pools[i] = generate_pool(
                generator, maze, config.pool_size, config.seed + round_, config.pool_noise
            )
            if eval_views[i] is None:  # the curve keeps its first generated goals
                eval_views[i] = pools[i][eval_sets[i][1], 0]
        learner.target_q.invalidate()

    def new_episode(i: int) -> tuple[np.ndarray, int]:
        start, goal = samplers[i].sample(rng)
        cells = mazes[i].free_cells
        obs, info = envs[i].reset(
            options={"start": tuple(cells[start]), "goal": tuple(cells[goal])}
        )
        memory.begin(obs, info)
        return obs, goal

    def evaluate(row: dict[str, float]) -> None:
        true_rates, gen_rates = [], []
        for i, maze in enumerate(mazes):
            starts, goals = eval_sets[i]
            for views, rates in ((None, true_rates), (eval_views[i], gen_rates)):
                if rates is gen_rates and views is None:
                    continue
                if env_kind == EnvKind.CONTINUOUS:
                    tasks = list(zip(starts, goals, strict=True))
                    rate = evaluate_landmark_continuous(
                        network, envs[i], tasks, config.episode_length, views
                    )
                else:
                    rate = evaluate_one_step(network, maze, panoramas[i], starts, goals, views)
                rates.append(rate)
        # One-step success with generated goals (the paper's Appendix D curve) exists only
        # when a generator made the goals; with true goals it has its own key.
        row["eval/one_step_success_true_goal"] = float(np.mean(true_rates))
        # Channels alive in the deadest conv block, on (up to) the first 64 cells' panoramas.
        row["train/encoder_live_channels"] = live_channels(network.encoder, panoramas[0][:64])
        if gen_rates:
            row["eval/one_step_success"] = float(np.mean(gen_rates))

    if generator is not None:
        refresh_pools(0)
    tick = max(1, config.total_steps // 200)
    history: list[dict[str, float]] = []
    losses: list[float] = []
    reach_acc: list[float] = []
    maze_i, episode = 0, 0
    obs, goal_i = new_episode(0)
    started = time.perf_counter()
    first = 1
    identity = {
        "config": config.to_dict(),
        "mazes": [m.digest for m in mazes],
        "env": env_kind,
        "precision": precision,
        "device": device.partition(":")[0],
        "generator": generator is not None,
    }
    saved = resume.load(identity) if resume is not None else None
    if saved is not None:
        # Pools are made again: round 0 above, the saved round from the generator's random
        # state before it (a CVAE draws its z from its own stream; see resume.py).
        done_steps = int(saved["step"])
        if generator is not None and int(saved["pool_round"]) > 0:
            set_rng_state_of(generator, saved["pool_rng"])
            refresh_pools(int(saved["pool_round"]))
        learner.load_state_dict(saved["learner"])
        memory.load_state_dict(saved["memory"])
        observations = []
        for env, state in zip(envs, saved["envs"], strict=True):
            if isinstance(state, dict):  # the continuous env's (``ContinuousMazeEnv.state``)
                observations.append(env.set_state(state))
            else:
                cell, goal, steps = state
                env.cell, env.goal, env.steps = tuple(cell), tuple(goal), int(steps)
                observations.append(env.panorama(env.cell))
        maze_i, episode, goal_i = int(saved["maze_i"]), int(saved["episode"]), int(saved["goal_i"])
        obs = observations[maze_i]
        history, losses, reach_acc = saved["history"], saved["losses"], saved["reach_acc"]
        rng.bit_generator.state = saved["rng"]
        torch.set_rng_state(saved["torch_rng"])
        started -= float(saved["elapsed_s"])
        first = done_steps + 1

    def snapshot(step: int) -> dict[str, Any]:
        return {
            "step": step,
            "learner": learner.state_dict(),
            "memory": memory.state_dict(),
            "envs": [
                e.state()
                if env_kind == EnvKind.CONTINUOUS
                else (list(e.cell), list(e.goal), e.steps)
                for e in envs
            ],
            "maze_i": maze_i,
            "episode": episode,
            "goal_i": goal_i,
            "history": history,
            "losses": losses,
            "reach_acc": reach_acc,
            "rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "pool_round": pool_round[0],
            "pool_rng": pool_round[1],
            "elapsed_s": time.perf_counter() - started,
        }

    for step in range(first, config.total_steps + 1):
        # Act epsilon-greedily towards the goal's true panorama; store the transition.
        eps = config.epsilon(step)
        if rng.random() < eps:
            action = int(rng.integers(4))
        else:
            goal_view = panoramas[maze_i][goal_i]
            action = actor(obs, goal_view, (maze_i, goal_i, learner.updates))
        obs, _, terminated, truncated, info = envs[maze_i].step(action)
        memory.add(maze_i, action, obs, info, goal_i, terminated)
        if terminated or truncated:
            episode += 1
            if len(mazes) > 1 and episode % config.switch_every == 0:
                maze_i = (maze_i + 1) % len(mazes)
            obs, goal_i = new_episode(maze_i)
        if generator is not None and step % config.pool_refresh == 0:
            refresh_pools(step // config.pool_refresh)
        # Learn: a batch with relabelled goals, one double-DQN update, the target's update.
        if step >= config.learning_starts and step % config.update_every == 0:
            pool = pools[maze_i].shape[1] if pools[maze_i] is not None else 1
            batch = memory.sample(
                config.batch_size, rng, config.relabel_proportion, pool, config.hindsight
            )
            loss, accuracy = learner.update(batch)
            losses.append(loss)
            if accuracy is not None:
                reach_acc.append(accuracy)
        if config.target_update == "hard" and step % config.target_period == 0:
            learner.copy_target()
        # Log: the training curve every eval_every steps.
        row: dict[str, float] = {}
        if step % config.eval_every == 0 or step == config.total_steps:
            row = {
                "step": float(step),
                "train/updates": float(learner.updates),
                "train/epsilon": eps,
                "train/loss": float(np.mean(losses)) if losses else float("nan"),
                "train/replay_bytes_per_transition": float(memory.replay.bytes_per_transition),
                "time/elapsed_s": time.perf_counter() - started,
            }
            if reach_acc:
                row["train/reach_accuracy"] = float(np.mean(reach_acc))
            evaluate(row)
            history.append(row)
            losses, reach_acc = [], []
            if env_kind == EnvKind.CONTINUOUS:
                obs, goal_i = new_episode(maze_i)  # the evaluation moved the env
        if progress is not None and (row or step % tick == 0):
            progress(step, config.total_steps, row)
        if resume is not None and step < config.total_steps and resume.due():
            resume.save(identity, snapshot(step))
    for env in envs:
        env.close()
    network.eval()
    return ControllerTrainResult(
        network=network,
        config=config,
        maze_specs=tuple(m.name for m in mazes),
        history=history,
        precision=precision,
        resumed_from=first - 1,
        device=device,
    )
