"""Training Map Planner's UVFA with HER on true states (docs/field-notes.md), discrete or
continuous.

Episodes start and aim anywhere in the maze, epsilon-greedy on Q. Replay keeps whole
episodes; a sampled transition's goal is, with proportion k/(k+1), a state achieved later in
the same episode ('future'). Reward -1 unless the next achieved state is within the threshold
of the goal (then 0 and terminal). Double-DQN targets are clipped to [-1/(1-gamma), 0].
The checkpoint keeps a pool of achieved goals per training maze: the landmark buffer.

A ``Resume`` takes the run's whole state at an episode's end every so often: the UVFA, its
target, Adam, the replay, the generator and the counters; a rerun that finds it takes up from
there to the bit (``tests/test_resume.py``). Neither world holds anything between episodes:
the next episode places the sphere at rest, and a fresh physics world given a state takes
the same steps after it as the one that saved it (``MazePhysics.set_state``).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from roughnav.baselines.mapplanner.config import MapPlannerConfig
from roughnav.baselines.mapplanner.uvfa import UVFA, normalise
from roughnav.env_kind import EnvKind
from roughnav.learned.controller.dqn import double_dqn_targets, soft_update
from roughnav.learned.device import resolve_device
from roughnav.learned.resume import Resume
from roughnav.learned.runtime import deterministic_torch
from roughnav.maze import Maze
from roughnav.maze.core import Cell
from roughnav.sim.physics import MazePhysics
from roughnav.sim.renderer import cell_centre
from roughnav.storage import atomic_torch_save, load_checkpoint, load_state

Progress = Callable[[int, int, dict[str, float]], None]

#: The kind Map Planner resume files carry (``roughnav.learned.resume.Resume``).
RESUME_KIND = "map-planner-resume"
#: The replay's arrays and counters a resume file keeps.
REPLAY_FIELDS = ("states", "actions", "goals", "mazes", "size", "_next")


class TileWorld:
    """True-state stepping of the discrete env: tile centres, no rendering."""

    state_dim = 2

    def __init__(self, maze: Maze) -> None:
        self.maze = maze
        self.cell: Cell = (0, 0)

    def reset(self, cell: Cell) -> np.ndarray:
        """Place the robot on a tile; its state."""
        self.cell = cell
        return np.array(cell_centre(self.maze, cell), dtype=np.float32)

    def step(self, action: int) -> np.ndarray:
        """One tile move; the new state."""
        self.cell = self.maze.step(self.cell, int(action))
        return np.array(cell_centre(self.maze, self.cell), dtype=np.float32)

    def close(self) -> None:
        """Nothing to release."""


class PhysicsWorld:
    """True-state stepping of the continuous env: the same sphere physics, no rendering."""

    state_dim = 4

    def __init__(self, maze: Maze) -> None:
        self.maze = maze
        self.physics = MazePhysics(maze)

    def _state(self) -> np.ndarray:
        return np.concatenate([self.physics.position, self.physics.velocity]).astype(np.float32)

    def reset(self, cell: Cell) -> np.ndarray:
        """Place the robot at rest at a tile centre; its state."""
        self.physics.reset(*cell_centre(self.maze, cell))
        return self._state()

    def step(self, action: int) -> np.ndarray:
        """One acceleration step; the new state."""
        self.physics.step(int(action))
        return self._state()

    def close(self) -> None:
        """Release the physics client."""
        self.physics.close()


def make_world(maze: Maze, env: str) -> TileWorld | PhysicsWorld:
    """The true-state world of an env kind."""
    return PhysicsWorld(maze) if env == EnvKind.CONTINUOUS else TileWorld(maze)


class EpisodeReplay:
    """Whole fixed-length episodes: states (T+1, S), actions (T), goals (2), maze ids."""

    def __init__(self, capacity: int, length: int, state_dim: int) -> None:
        self.states = np.zeros((capacity, length + 1, state_dim), np.float32)
        self.actions = np.zeros((capacity, length), np.int64)
        self.goals = np.zeros((capacity, 2), np.float32)
        self.mazes = np.zeros(capacity, np.int64)
        self.capacity, self.length, self.size, self._next = capacity, length, 0, 0

    def add(self, states: np.ndarray, actions: np.ndarray, goal: np.ndarray, maze: int) -> None:
        """Store one episode."""
        i = self._next
        self.states[i], self.actions[i], self.goals[i], self.mazes[i] = states, actions, goal, maze
        self._next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(
        self, n: int, her_k: int, threshold: float, rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """A batch with 'future' relabelling at proportion her_k / (her_k + 1)."""
        e = rng.integers(self.size, size=n)
        t = rng.integers(self.length, size=n)
        goals = self.goals[e].copy()
        relabel = rng.random(n) < her_k / (her_k + 1)
        future = t + 1 + (rng.random(n) * (self.length - t)).astype(np.int64)
        future = np.minimum(future, self.length)
        goals[relabel] = self.states[e[relabel], future[relabel], :2]
        next_states = self.states[e, t + 1]
        reached = np.linalg.norm(next_states[:, :2] - goals, axis=1) <= threshold
        return {
            "states": self.states[e, t],
            "actions": self.actions[e, t],
            "next_states": next_states,
            "goals": goals,
            "rewards": np.where(reached, 0.0, -1.0).astype(np.float32),
            "dones": reached,
            "mazes": self.mazes[e],
            "relabelled": relabel,
        }


@dataclass
class MapPlannerTrainResult:
    """The trained UVFA, its config, the landmark pools and the training curve."""

    network: UVFA
    config: MapPlannerConfig
    pools: dict[str, np.ndarray]
    mazes: list[str]
    history: list[dict[str, float]] = field(default_factory=list)
    resumed_from: int = 0
    """The env step a resumed run took up from (0: it started afresh)."""
    device: str = "cpu"
    """The device it trained on (the returned UVFA is on the CPU, where it plans)."""


def _greedy(network: UVFA, states: np.ndarray, goals: np.ndarray, maze: Maze) -> np.ndarray:
    device = next(network.parameters()).device
    with torch.no_grad():
        q = network(
            torch.from_numpy(normalise(states, maze)).to(device),
            torch.from_numpy(normalise(goals, maze)).to(device),
        )
    return q.argmax(dim=1).cpu().numpy()


def train_map_planner(
    mazes: Sequence[Maze],
    config: MapPlannerConfig,
    progress: Progress | None = None,
    resume: Resume | None = None,
    device: str | None = None,
) -> MapPlannerTrainResult:
    """Train the UVFA on the mazes (alternating every switch_every episodes); seeded.

    ``resume``: where the run's state is written every so often and taken up from by a
    rerun; removed when training ends. ``device``: where the updates run (default: the
    run's, ``roughnav.learned.device``); the returned UVFA is on the CPU."""
    with deterministic_torch(threads=torch.get_num_threads()):
        result = _train(list(mazes), config, progress, resume, resolve_device(device))
    if resume is not None:
        resume.clear()
    return result


def _tensor_or_int(value: np.ndarray | int) -> torch.Tensor | int:
    return torch.from_numpy(value) if isinstance(value, np.ndarray) else value


def _identity(mazes: list[Maze], config: MapPlannerConfig, device: str) -> dict[str, Any]:
    return {
        "config": config.to_dict(),
        "mazes": [m.digest for m in mazes],
        "device": device.partition(":")[0],
    }


def _train(
    mazes: list[Maze],
    config: MapPlannerConfig,
    progress: Progress | None,
    resume: Resume | None = None,
    device: str = "cpu",
) -> Any:
    rng = np.random.default_rng([config.seed, 17])
    torch.manual_seed(config.seed)
    worlds = [make_world(m, config.env) for m in mazes]
    state_dim = worlds[0].state_dim
    network = UVFA(state_dim, config.hidden).to(device)  # initialised on the CPU
    target = copy.deepcopy(network)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.lr)
    replay = EpisodeReplay(config.buffer_episodes, config.episode_length, state_dim)
    history: list[dict[str, float]] = []
    successes: list[float] = []
    steps, episode, last_loss = 0, 0, float("nan")
    identity = _identity(mazes, config, device)
    saved = resume.load(identity) if resume is not None else None
    if saved is not None:
        network.load_state_dict(saved["network"])
        target.load_state_dict(saved["target"])
        optimiser.load_state_dict(saved["optimiser"])
        for name in REPLAY_FIELDS:
            value = saved["replay"][name]
            setattr(replay, name, value.numpy() if torch.is_tensor(value) else int(value))
        rng.bit_generator.state = saved["rng"]
        torch.set_rng_state(saved["torch_rng"])
        history, successes = list(saved["history"]), list(saved["successes"])
        steps, episode, last_loss = int(saved["steps"]), int(saved["episode"]), saved["loss"]
    resumed_from = steps
    report_every = max(config.total_steps // 20, 1)
    while steps < config.total_steps:
        m = (episode // config.switch_every) % len(mazes)
        maze, world = mazes[m], worlds[m]
        cells = maze.free_cells
        i, j = rng.choice(len(cells), size=2, replace=False)
        goal = np.array(cell_centre(maze, tuple(cells[j])), dtype=np.float32)
        states = np.zeros((config.episode_length + 1, state_dim), np.float32)
        actions = np.zeros(config.episode_length, np.int64)
        states[0] = world.reset(tuple(int(v) for v in cells[i]))
        success = False
        for t in range(config.episode_length):
            frac = min(steps / max(config.epsilon_decay_steps, 1), 1.0)
            epsilon = config.epsilon_start + frac * (config.epsilon_end - config.epsilon_start)
            if rng.random() < epsilon:
                a = int(rng.integers(4))
            else:
                a = int(_greedy(network, states[t : t + 1], goal[None], maze)[0])
            actions[t] = a
            states[t + 1] = world.step(a)
            success |= bool(np.linalg.norm(states[t + 1, :2] - goal) <= config.threshold)
            steps += 1
            if replay.size and steps >= config.learning_starts and steps % config.update_every == 0:
                last_loss = _update(network, target, optimiser, replay, mazes, config, rng)
                soft_update(target, network, config.tau)
            if steps % report_every == 0 or steps == config.total_steps:
                rate = float(np.mean(successes[-100:])) if successes else 0.0
                row = {"step": float(steps), "loss": last_loss, "epsilon": epsilon}
                row["success_rate"] = rate
                history.append(row)
                if progress is not None:
                    progress(steps, config.total_steps, row)
        replay.add(states, actions, goal, m)
        successes.append(float(success))
        episode += 1
        if resume is not None and steps < config.total_steps and resume.due():
            state = {
                "network": network.state_dict(),
                "target": target.state_dict(),
                "optimiser": optimiser.state_dict(),
                # Tensors, not numpy arrays: resume files load with weights_only=True.
                "replay": {n: _tensor_or_int(getattr(replay, n)) for n in REPLAY_FIELDS},
                "rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "history": history,
                "successes": successes,
                "steps": steps,
                "episode": episode,
                "loss": last_loss,
            }
            resume.save(identity, state)
    pools = {}
    for m, maze in enumerate(mazes):
        achieved = replay.states[: replay.size][replay.mazes[: replay.size] == m, :, :2]
        achieved = achieved.reshape(-1, 2)
        keep = rng.choice(len(achieved), size=min(config.pool_size, len(achieved)), replace=False)
        pools[maze.digest] = achieved[np.sort(keep)]
    for world in worlds:
        world.close()
    names = [m.name for m in mazes]
    network = network.cpu()
    return MapPlannerTrainResult(network, config, pools, names, history, resumed_from, device)


def _update(
    network: UVFA,
    target: UVFA,
    optimiser: torch.optim.Optimizer,
    replay: EpisodeReplay,
    mazes: list[Maze],
    config: MapPlannerConfig,
    rng: np.random.Generator,
) -> float:
    batch = replay.sample(config.batch_size, config.her_k, config.threshold, rng)
    # Rows come from several mazes only in multi-maze training; normalise each by its maze.
    s = np.empty_like(batch["states"])
    s2 = np.empty_like(batch["next_states"])
    g = np.empty_like(batch["goals"])
    for m in np.unique(batch["mazes"]):
        rows = batch["mazes"] == m
        s[rows] = normalise(batch["states"][rows], mazes[m])
        s2[rows] = normalise(batch["next_states"][rows], mazes[m])
        g[rows] = normalise(batch["goals"][rows], mazes[m])
    device = next(network.parameters()).device

    def on(array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).to(device)

    s_t, s2_t, g_t = on(s), on(s2), on(g)
    with torch.no_grad():
        y = double_dqn_targets(
            on(batch["rewards"]),
            on(batch["dones"]),
            network(s2_t, g_t),
            target(s2_t, g_t),
            config.gamma,
        ).clamp(-1.0 / (1.0 - config.gamma), 0.0)
    q = network(s_t, g_t).gather(1, on(batch["actions"])[:, None]).squeeze(1)
    loss = F.mse_loss(q, y)
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    optimiser.step()
    return float(loss.detach())


def save_map_planner(result: MapPlannerTrainResult, path: str | os.PathLike[str]) -> Path:
    """Write a self-contained checkpoint (network, config, landmark pools) atomically."""
    return atomic_torch_save(
        {
            "kind": "map-planner",
            "state_dict": result.network.state_dict(),
            "state_dim": result.network.state_dim,
            "config": result.config.to_dict(),
            # Tensors, not numpy arrays: checkpoints load with weights_only=True.
            "pools": {k: torch.as_tensor(np.asarray(v)) for k, v in result.pools.items()},
            "mazes": result.mazes,
            "history": result.history,
        },
        path,
    )


def load_map_planner(path: str | os.PathLike[str]) -> MapPlannerTrainResult:
    """Read a checkpoint written by save_map_planner."""
    data = load_checkpoint(
        path,
        "map-planner",
        "Map Planner",
        ("config", "state_dim", "state_dict", "pools", "mazes", "history"),
    )
    config = MapPlannerConfig.from_dict(data["config"])
    network = UVFA(int(data["state_dim"]), config.hidden)
    load_state(network, data["state_dict"], path, "Map Planner")
    network.eval()
    pools = {k: np.asarray(v, dtype=np.float32) for k, v in data["pools"].items()}
    return MapPlannerTrainResult(network, config, pools, list(data["mazes"]), data["history"])


__all__ = [
    "EpisodeReplay",
    "MapPlannerTrainResult",
    "PhysicsWorld",
    "TileWorld",
    "load_map_planner",
    "make_world",
    "save_map_planner",
    "train_map_planner",
]
