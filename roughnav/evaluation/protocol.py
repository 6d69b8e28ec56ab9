"""The evaluation protocol (paper Section 5): every method on the same tasks and budget.

Episodes are grouped in blocks, one per (maze, training seed, distance). A block runs its
tasks in order on one topological map (deletions persist across them under the ``authors``
navigator; the ``paper`` one builds the map fresh for each task), so blocks, not episodes,
run in lockstep; each episode draws from its own seeded generator, so batched and
one-at-a-time evaluation give identical results.

Besides the per-episode results (with ``outcome``: goal, budget, no-path, no-route), the evaluation
returns an edge table: per episode and directed edge tried, the attempts, successes, whether
the episode deleted it, whether it is truly traversable (both cells free in the true maze),
and whether the landmark's patch on the rough map differs from the true one (map noise).
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from roughnav.env_kind import EnvKind, check_env
from roughnav.envs import ContinuousMazeEnv, DiscreteMazeEnv
from roughnav.errors import RoughnavError
from roughnav.evaluation.methods import Method, MethodSetup
from roughnav.evaluation.results import COLUMNS
from roughnav.evaluation.tasks import DEFAULT_DISTANCES, DEFAULT_TASKS, Task, sample_tasks
from roughnav.maze.core import Maze
from roughnav.planning import (
    EpisodeRecord,
    NavigatorConfig,
    Planner,
    TopologicalMap,
    navigate,
    run_lockstep,
)
from roughnav.planning.topomap import TopoMapExport
from roughnav.roughmap import NoiseKind, RoughMap, add_noise
from roughnav.sim import default_cache


@dataclass(frozen=True)
class EvaluationConfig:
    """The protocol's settings (defaults: the paper's)."""

    distances: tuple[int, ...] = DEFAULT_DISTANCES
    """True start-goal distances, in tiles."""
    n_tasks: int = DEFAULT_TASKS
    """Start-goal pairs per distance and maze."""
    task_seed: int = 0
    """Seed of the task sets (fixed across methods)."""
    budget: int = 100
    """Env steps per episode."""
    noise: float = 0.0
    """Map-noise proportion q."""
    noise_kind: NoiseKind | str = NoiseKind.FLIP
    """Map-noise kind: built-in, or a plug-in's name (``roughnav.roughmap.noise_function``)."""
    noise_seed: int = 0
    """Seed of the map noise (combined with the maze)."""
    batched: bool = True
    """Run blocks in lockstep (batched controller calls) rather than one at a time."""
    env: str = EnvKind.DISCRETE.value
    """discrete (tile moves) or continuous (acceleration actions; success within a radius)."""
    reach_radius: float = 0.3
    """continuous: the goal or a landmark is reached within this many tiles of its centre."""

    def __post_init__(self) -> None:
        check_env(self.env)
        for key, value in (("n_tasks", self.n_tasks), ("budget", self.budget)):
            if value < 1:
                raise RoughnavError(f"{key} {value} must be >= 1")


@dataclass
class BlockOutcome:
    """One (maze, training seed, distance) block: its episodes and final topological map."""

    maze: Maze
    train_seed: int
    distance: int
    tasks: tuple[Task, ...]
    records: list[EpisodeRecord] = field(default_factory=list)
    topomap: TopoMapExport | None = None
    roughmap: RoughMap | None = None


EDGE_COLUMNS = (
    "method",
    "maze_size",
    "maze",
    "train_seed",
    "distance",
    "task",
    "src",
    "dst",
    "attempts",
    "successes",
    "lost_attempts",
    "lost_successes",
    "deleted",
    "traversable",
    "patch_wrong",
)


@dataclass
class EvaluationResult:
    """The results table, the distances mazes lacked, every block for figures, and the
    per-episode edge table for the diagnosis."""

    results: pd.DataFrame
    missing: pd.DataFrame
    blocks: list[BlockOutcome]
    edges: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(EDGE_COLUMNS)))


def episode_rng(maze: Maze, train_seed: int, distance: int, task: int) -> np.random.Generator:
    """The seeded generator of one episode (sampled landmarks, retry exploration)."""
    return np.random.default_rng([int(maze.digest[:8], 16), train_seed, distance, task, 15])


def edge_rows(
    maze: Maze,
    roughmap: RoughMap,
    record: EpisodeRecord,
    base: dict[str, Any],
    exact: RoughMap | None = None,
) -> list[dict[str, Any]]:
    """One row per directed edge an episode tried or deleted: attempts, successes, those begun
    off the believed cell (lost), deleted, truly traversable, and whether the target's rough
    patch is wrong."""
    exact = exact if exact is not None else RoughMap.from_maze(maze)
    tally: dict[tuple, list[int]] = {}
    lost_flags = record.lost or [False] * len(record.attempts)
    for (a, b, reached), lost in zip(record.attempts, lost_flags, strict=True):
        counts = tally.setdefault((a, b), [0, 0, 0, 0])
        counts[0] += 1
        counts[1] += int(reached)
        counts[2] += int(lost)
        counts[3] += int(lost and reached)
    deleted = set(record.deleted)
    for edge in deleted:
        tally.setdefault(edge, [0, 0, 0, 0])
    rows = []
    for (a, b), (attempts, successes, lost, lost_successes) in sorted(tally.items()):
        rows.append(
            {
                **base,
                "src": f"{a[0]},{a[1]}",
                "dst": f"{b[0]},{b[1]}",
                "attempts": attempts,
                "successes": successes,
                "lost_attempts": lost,
                "lost_successes": lost_successes,
                "deleted": (a, b) in deleted,
                "traversable": bool(maze.is_free(a) and maze.is_free(b)),
                "patch_wrong": bool(np.any(roughmap.patch(b) != exact.patch(b))),
            }
        )
    return rows


def rough_map_for(maze: Maze, config: EvaluationConfig) -> RoughMap:
    """The maze's rough map under the configured noise (seeded by noise seed and maze)."""
    exact = RoughMap.from_maze(maze)
    if config.noise <= 0:
        return exact
    seed = np.random.default_rng([config.noise_seed, int(maze.digest[:8], 16)])
    return add_noise(exact, config.noise, config.noise_kind, seed=seed)


def make_env(maze: Maze, panoramas: np.ndarray, config: EvaluationConfig) -> Any:
    """The env a block runs in."""
    if config.env == EnvKind.CONTINUOUS:
        return ContinuousMazeEnv(
            maze=maze, max_steps=config.budget, reach_radius=config.reach_radius
        )
    return DiscreteMazeEnv(maze=maze, panoramas=panoramas, max_steps=config.budget)


def _block(
    outcome: BlockOutcome,
    setup: MethodSetup,
    roughmap: RoughMap,
    panoramas: np.ndarray,
    config: EvaluationConfig,
    on_episode: Callable[[], None] | None = None,
) -> Generator[Any, Any, BlockOutcome]:
    nav = setup.navigator
    env = make_env(outcome.maze, panoramas, config)
    max_failures = nav.max_failures
    topomap = TopologicalMap(roughmap, max_failures, nav.wall_cost)
    for task in outcome.tasks:
        if not nav.persist_deletions:
            topomap = TopologicalMap(roughmap, max_failures, nav.wall_cost)
        rng = episode_rng(outcome.maze, outcome.train_seed, outcome.distance, task.index)
        record = yield from navigate(
            env, topomap, setup.generator, nav, task.start, task.goal, rng=rng
        )
        outcome.records.append(record)
        if on_episode is not None:
            on_episode()
    outcome.topomap = topomap.export()
    outcome.roughmap = roughmap
    env.close()
    return outcome


def _check_steps(name: str, navigator: NavigatorConfig, env: str) -> None:
    """Refuse a tile navigator (one step per landmark) under a planner in the continuous env.

    A landmark is about 5-6 physics steps away there, so one step per landmark fails every edge
    it tries; ``navigator_for(env, ...)`` (the CLI and the studies) gives about 20.
    """
    if env == EnvKind.CONTINUOUS and navigator.planner is not Planner.NONE:
        if navigator.steps_per_landmark < 2:
            raise RoughnavError(
                f"method {name!r}: steps_per_landmark {navigator.steps_per_landmark} is a tile "
                "navigator's; the continuous env needs >= 2 (a tile is about 6 steps; build it "
                "with navigator_for('continuous', {...}), which gives 20)"
            )


def evaluate(
    method: Method,
    mazes: Sequence[Maze],
    config: EvaluationConfig | None = None,
    train_seeds: Sequence[int] = (0,),
    progress: Callable[[int, int, dict[str, float]], None] | None = None,
) -> EvaluationResult:
    """Run a method on every maze's task sets; one results row per episode.

    ``progress(episodes done, episodes in all, {})`` is called as episodes finish.
    """
    config = config or EvaluationConfig()
    cache = default_cache()
    groups: dict[int, tuple[Any, list[Generator[Any, Any, BlockOutcome]]]] = {}
    missing_rows = []
    counter = [0, 0]  # episodes done, episodes in all

    def tick() -> None:
        counter[0] += 1
        if progress is not None:
            progress(counter[0], counter[1], {})

    for maze in mazes:
        panoramas = cache.get(maze)
        roughmap = rough_map_for(maze, config)
        taskset = sample_tasks(maze, config.distances, config.n_tasks, config.task_seed)
        for train_seed in train_seeds:
            setup = method.setup(maze, roughmap, panoramas, train_seed)
            _check_steps(method.name, setup.navigator, config.env)
            if setup.navigator.budget != config.budget:
                navigator = replace(setup.navigator, budget=config.budget)
                setup = replace(setup, navigator=navigator)
            for d in taskset.missing:
                missing_rows.append(
                    {
                        "method": method.name,
                        "maze_size": maze.height,
                        "maze": maze.name,
                        "train_seed": train_seed,
                        "noise_seed": config.noise_seed,
                        "distance": d,
                    }
                )
            group = groups.setdefault(id(setup.controller), (setup.controller, []))
            for d, tasks in taskset.tasks.items():
                outcome = BlockOutcome(maze=maze, train_seed=train_seed, distance=d, tasks=tasks)
                group[1].append(_block(outcome, setup, roughmap, panoramas, config, tick))
                counter[1] += len(tasks)
    blocks: list[BlockOutcome] = []
    for controller, gens in groups.values():
        if config.batched:
            blocks.extend(run_lockstep(gens, controller))
        else:
            for key, gen in enumerate(gens):
                blocks.extend(run_lockstep([gen], controller, keys=[key]))
    rows, edges = [], []
    exact_maps: dict[str, RoughMap] = {}
    for block in blocks:
        maze = block.maze
        exact = exact_maps.setdefault(maze.digest, RoughMap.from_maze(maze))
        for task, record in zip(block.tasks, block.records, strict=True):
            base = {
                "method": method.name,
                "maze_size": maze.height,
                "maze": maze.name,
                "train_seed": block.train_seed,
                "distance": block.distance,
                "task": task.index,
            }
            edges.extend(edge_rows(maze, block.roughmap, record, base, exact))
            rows.append(
                {
                    "method": method.name,
                    "maze_size": maze.height,
                    "maze_seed": maze.seed,
                    "maze": maze.name,
                    "train_seed": block.train_seed,
                    "noise_seed": config.noise_seed,
                    "distance": block.distance,
                    "task": task.index,
                    "success": bool(record.success),
                    "steps": record.steps,
                    "replans": record.replans,
                    "deleted_edges": record.deleted_edges,
                    "outcome": record.outcome,
                }
            )
    results = pd.DataFrame(rows, columns=list(COLUMNS))
    missing = pd.DataFrame(
        missing_rows,
        columns=["method", "maze_size", "maze", "train_seed", "noise_seed", "distance"],
    )
    edge_table = pd.DataFrame(edges, columns=list(EDGE_COLUMNS))
    return EvaluationResult(results=results, missing=missing, blocks=blocks, edges=edge_table)
