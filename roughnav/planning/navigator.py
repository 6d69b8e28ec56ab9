"""The hierarchical navigator: Algorithm 1 of the paper (Appendix A), and its ablations.

An episode is written as a Python generator that reads top to bottom like Algorithm 1. Each
time it needs the controller it yields a request (an action, or a reach probability) and is
sent the answer. ``run_lockstep`` drives many such episodes at once and batches their requests
into one controller call, so a learned controller's forward pass is batched.

Planners:
- ``dynamic`` (our-dyna-map): replan with Dijkstra at every landmark; a failed landmark sends the
  robot back to the previous landmark (its goal: the real observation recorded there) and
  counts a failure on the edge, deleted past ``max_failures``; if the plan says the goal is
  reached but the environment disagrees, the last edge is deleted.
- ``open-loop`` (our-2d-map): plan once on the rough map and follow the path, with no updates;
  a landmark not reached is tried again.
- ``none`` (our-no-map): the controller is given the final goal's true panorama directly.

Every env step counts against the budget, the way back after a failure included.

Named navigators (``NAVIGATOR_PROFILES``):
- ``paper``: as the text says (Section 4.3, Algorithm 1): an edge is deleted at its first
  failure, the map is built fresh from the rough map for each task, and every landmark
  request samples a fresh z for each generated view.
- ``authors``: the authors' code (docs/field-notes.md): deleted after more than 10 failures (3 in
  the
  continuous env), failures and deletions kept across the tasks of a block, a fresh z per
  view.
Each setting is also a method option (``wall_cost``, beyond the paper, lets the map try the
cells the rough map calls walls: ``roughnav.planning.topomap``); ``landmark_z: checkpoint``
keeps the CVAE config's own choice (roughnav's ``default`` CVAE decodes at z = 0);
``landmark_z: zero-first`` (beyond the paper) decodes an edge's first attempt at z = 0, the
most faithful image, and each retry at a fresh z, so a retry is not the same attempt again.

Each episode records why it ended (``outcome``: goal, budget, no-path when deletions cut the
last route, no-route when the rough map never had one) and every landmark
attempt (edge, reached or not) and deletion, for ``roughnav diagnose``.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from roughnav.env_kind import EnvKind
from roughnav.errors import RoughnavError
from roughnav.maze.core import Cell
from roughnav.planning.interfaces import (
    CellController,
    LandmarkGenerator,
    LocalController,
    StateController,
)
from roughnav.planning.topomap import (
    CONTINUOUS_MAX_FAILURES,
    TILE_MAX_FAILURES,
    TopologicalMap,
)
from roughnav.roughmap import N_DIRECTIONS
from roughnav.sim.renderer import cell_centre


class Planner(StrEnum):
    """How landmarks are proposed."""

    DYNAMIC = "dynamic"
    OPEN_LOOP = "open-loop"
    NONE = "none"


class ReachSignal(StrEnum):
    """Who says a landmark is reached: the environment (oracle) or the controller (pred)."""

    ORACLE = "oracle"
    PRED = "pred"


def parse_choice(enum: type[StrEnum], value: str, what: str) -> Any:
    """An enum member from its value, or a one-line error listing the allowed values."""
    try:
        return enum(value)
    except ValueError:
        allowed = ", ".join(m.value for m in enum)
        raise RoughnavError(f"unknown {what} {value!r}: use one of {allowed}") from None


class LandmarkZ(StrEnum):
    """How a landmark's panorama is generated: the CVAE config's choice, z = 0, z ~ N(0, I),
    or z = 0 on an edge's first attempt and z ~ N(0, I) on each retry (beyond the paper)."""

    CHECKPOINT = "checkpoint"
    ZERO = "zero"
    SAMPLE = "sample"
    ZERO_FIRST = "zero-first"


#: Named navigators: the settings each fixes (max_failures per env kind).
NAVIGATOR_PROFILES: dict[str, dict[str, Any]] = {
    "paper": {
        "max_failures": {EnvKind.DISCRETE: 0, EnvKind.CONTINUOUS: 0},
        "persist_deletions": False,
        "landmark_z": LandmarkZ.SAMPLE,
    },
    "authors": {
        "max_failures": {
            EnvKind.DISCRETE: TILE_MAX_FAILURES,
            EnvKind.CONTINUOUS: CONTINUOUS_MAX_FAILURES,
        },
        "persist_deletions": True,
        "landmark_z": LandmarkZ.SAMPLE,
    },
}


@dataclass(frozen=True)
class NavigatorConfig:
    """Settings of the navigator (defaults: the authors' tile variant, docs/field-notes.md)."""

    planner: Planner = Planner.DYNAMIC
    """dynamic (our-dyna-map), open-loop (our-2d-map) or none (our-no-map)."""
    reach_signal: ReachSignal = ReachSignal.ORACLE
    """oracle (environment) or pred (the controller's reach head)."""
    steps_per_landmark: int = 1
    """Controller steps allowed per landmark: 1 for tiles, about 20 for continuous control."""
    max_failures: int = TILE_MAX_FAILURES
    """An edge is deleted after more than this many failed traversals."""
    persist_deletions: bool = True
    """Keep deletions across the episodes of one (maze, distance) block (the authors' code)."""
    budget: int = 100
    """Env steps per episode."""
    reach_threshold: float = 0.5
    """pred: a landmark counts as reached when the head's probability exceeds this."""
    landmark_z: LandmarkZ = LandmarkZ.CHECKPOINT
    """checkpoint (the CVAE config's choice), zero (z = 0) or sample (a fresh z per view)."""
    retry_epsilon: float = 0.0
    """On a retry of an edge that has failed before, each action is random with this
    probability (a greedy controller otherwise repeats its failure exactly)."""
    wall_cost: float | None = None
    """BEYOND THE PAPER: with a cost, believed walls are nodes entered at that cost and deleted
    at their first failure (None: the paper's map, free cells only)."""
    profile: str = "custom"
    """The named navigator these settings came from (paper, authors), or custom."""


@dataclass(frozen=True)
class ActRequest:
    """The episode asks for one action towards goal.

    ``state`` is the robot's true state (world (x, y) in tiles, plus the velocity in the
    continuous env) and ``goal_state`` the final goal's (x, y): only a ``StateController``
    (Map Planner, which the paper gives the true state) reads them.
    """

    observation: np.ndarray
    goal: np.ndarray
    state: tuple[float, ...] = (0.0, 0.0)
    goal_state: tuple[float, float] = (0.0, 0.0)
    cell: Cell | None = None
    """The robot's true tile and the tile it is sent to (``goal_cell``): only a
    ``CellController`` (an instrument) reads them."""
    goal_cell: Cell | None = None


@dataclass(frozen=True)
class ReachRequest:
    """The episode asks whether observation shows goal."""

    observation: np.ndarray
    goal: np.ndarray


@dataclass
class EpisodeRecord:
    """What happened in one episode, for the results table and the figures."""

    start: Cell
    goal: Cell
    success: bool = False
    steps: int = 0
    replans: int = 0
    deleted_edges: int = 0
    outcome: str = "budget"
    trajectory: list[Cell] = field(default_factory=list)
    initial_plan: list[Cell] | None = None
    plans: list[list[Cell]] = field(default_factory=list)
    failed_landmarks: list[Cell] = field(default_factory=list)
    attempts: list[tuple[Cell, Cell, bool]] = field(default_factory=list)
    """Every landmark attempt: (believed cell, landmark, reached)."""
    lost: list[bool] = field(default_factory=list)
    """Per attempt: the robot did not stand on the believed cell when it began (a failed way
    back leaves the belief wrong, and the next failure is charged to an edge not tried)."""
    deleted: list[tuple[Cell, Cell]] = field(default_factory=list)
    """The directed edges this episode deleted."""


@dataclass(frozen=True)
class LandmarkRequest:
    """The episode asks a z-sampling generator for a landmark's panorama: the patch and the
    episode's own draws of z (one per view), so many episodes' requests decode in one batch."""

    generator: Any
    patch: np.ndarray
    z: np.ndarray


Request = ActRequest | ReachRequest | LandmarkRequest
Episode = Generator[Request, Any, EpisodeRecord]


class _Robot:
    """The env seen by one episode: the latest observation, info and step count."""

    def __init__(self, env: Any, start: Cell, goal: Cell, budget: int) -> None:
        self.env = env.unwrapped
        self.env.max_steps = budget
        self.obs, self.info = self.env.reset(options={"start": start, "goal": goal})
        self.done = False
        self.budget = budget
        self.record = EpisodeRecord(start=start, goal=goal, trajectory=[self.info["cell"]])

    @property
    def state(self) -> tuple[float, ...]:
        """True state: (x, y, vx, vy) in the continuous env, the tile centre (x, y) on tiles."""
        if "position" in self.info:
            return tuple(self.info["position"]) + tuple(self.info["velocity"])
        return cell_centre(self.env.maze, self.info["cell"])

    @property
    def goal_state(self) -> tuple[float, float]:
        """True world (x, y) of the final goal tile's centre."""
        return cell_centre(self.env.maze, self.record.goal)

    def request(self, goal_view: np.ndarray, goal_cell: Cell) -> ActRequest:
        """An action request towards goal_view (the view of goal_cell), carrying the truth."""
        cell = self.info["cell"]
        return ActRequest(self.obs, goal_view, self.state, self.goal_state, cell, goal_cell)

    @property
    def out_of_budget(self) -> bool:
        return self.record.steps >= self.budget

    def at(self, cell: Cell) -> bool:
        """Oracle: the environment says the robot is at the landmark."""
        radius = getattr(self.env, "reach_radius", None)
        if radius is None:
            return self.info["cell"] == cell
        x, y = self.info["position"]
        cx, cy = cell_centre(self.env.maze, cell)
        return bool(np.hypot(x - cx, y - cy) <= radius)

    def step(self, action: int) -> None:
        self.obs, _, terminated, truncated, self.info = self.env.step(int(action))
        self.record.steps += 1
        self.record.trajectory.append(self.info["cell"])
        if terminated:
            self.done = True
            self.record.success = True
            self.record.outcome = "goal"
        elif truncated:
            self.done = True


def _reached(robot: _Robot, goal_view: np.ndarray, cell: Cell, config: NavigatorConfig) -> Any:
    if config.reach_signal is ReachSignal.ORACLE:
        return robot.at(cell)
    probability = yield ReachRequest(robot.obs, goal_view)
    return probability > config.reach_threshold


def _go_to(
    robot: _Robot,
    goal_view: np.ndarray,
    cell: Cell,
    config: NavigatorConfig,
    rng: np.random.Generator | None = None,
    epsilon: float = 0.0,
) -> Any:
    """Up to steps_per_landmark actions towards goal_view; True once the landmark is reached.

    With ``epsilon`` > 0 (a retry), each action is random with that probability."""
    for _ in range(config.steps_per_landmark):
        if robot.done or robot.out_of_budget:
            return False
        if epsilon > 0 and rng is not None and rng.random() < epsilon:
            action = int(rng.integers(robot.env.action_space.n))
        else:
            action = yield robot.request(goal_view, cell)
        robot.step(action)
        if robot.done:
            return robot.record.success
        if (yield from _reached(robot, goal_view, cell, config)):
            return True
    return False


def _return_to(robot: _Robot, goal_view: np.ndarray, cell: Cell, config: NavigatorConfig) -> Any:
    """Back to the previous landmark, unless already there."""
    if robot.done or (yield from _reached(robot, goal_view, cell, config)):
        return True
    return (yield from _go_to(robot, goal_view, cell, config))


def _landmark(
    generator: LandmarkGenerator,
    topomap: TopologicalMap,
    cell: Cell,
    rng: np.random.Generator,
    retry: bool = False,
) -> Any:
    """The generated panorama of a landmark. A z-sampling generator's z (and, on a retry of a
    failed edge, a ``resamples_on_retry`` one's) is drawn from the episode's rng and the
    decoding is requested, so that lockstep batches it; a generator that ``takes_rng``
    (retrieval) draws from the episode's rng directly."""
    if getattr(generator, "takes_rng", False):
        return generator.landmark(topomap.roughmap, cell, rng=rng)  # type: ignore[call-arg]
    resample = retry and getattr(generator, "resamples_on_retry", False)
    if resample or getattr(generator, "samples_z", False):
        latent = generator.model.arch.latent  # type: ignore[attr-defined]
        z = rng.standard_normal((N_DIRECTIONS, latent)).astype(np.float32)
        return (yield LandmarkRequest(generator, topomap.roughmap.patch(cell), z))
    return generator.landmark(topomap.roughmap, cell)


def navigate(
    env: Any,
    topomap: TopologicalMap,
    generator: LandmarkGenerator,
    config: NavigatorConfig,
    start: Cell,
    goal: Cell,
    rng: np.random.Generator | None = None,
) -> Episode:
    """One episode of Algorithm 1 (or an ablation) as a request-yielding generator.

    ``rng`` (the episode's own, so batched and one-at-a-time runs agree) draws sampled
    landmarks' z and the retry exploration."""
    rng = rng if rng is not None else np.random.default_rng([start[0], start[1], *goal])
    robot = _Robot(env, start, goal, config.budget)
    record = robot.record
    if config.planner is Planner.NONE:
        goal_view = robot.env.goal_panorama
        while not robot.done and not robot.out_of_budget:
            action = yield robot.request(goal_view, goal)
            robot.step(action)
        return record

    # The robot knows where it starts and where it must go, whatever the rough map says.
    topomap.add_node(start)
    topomap.add_node(goal)
    deleted_before = topomap.n_deleted
    believed, previous = start, start
    memory = {start: robot.obs}  # real observations recorded at reached landmarks
    plan = topomap.shortest_path(start, goal)
    record.initial_plan = plan
    if plan is None:
        record.outcome = "no-route"  # the rough map (with this block's deletions) has no route
        return record
    record.plans.append(plan)
    position = 1
    while not robot.done and not robot.out_of_budget:
        if believed == goal:
            # The plan says the goal is reached but the environment disagrees.
            topomap.delete_edge(previous, goal)
            record.deleted.append((previous, goal))
            record.failed_landmarks.append(goal)
            believed = previous
            yield from _return_to(robot, memory[believed], believed, config)
            continue
        if config.planner is Planner.DYNAMIC:
            landmark = topomap.next_landmark(believed, goal)
            if landmark is None:
                record.outcome = "no-path"
                break
        else:
            landmark = plan[position]
        retry = config.planner is Planner.DYNAMIC and topomap.failures(believed, landmark) > 0
        goal_view = yield from _landmark(generator, topomap, landmark, rng, retry)
        epsilon = config.retry_epsilon if retry else 0.0
        lost = robot.info["cell"] != believed
        reached = yield from _go_to(robot, goal_view, landmark, config, rng, epsilon)
        record.attempts.append((believed, landmark, bool(reached)))
        record.lost.append(bool(lost))
        if reached:
            previous, believed = believed, landmark
            memory[landmark] = robot.obs
            topomap.add_node(landmark)  # known free now (a believed wall, under wall_cost)
            position += 1
            continue
        if robot.done:
            break
        record.failed_landmarks.append(landmark)
        if config.planner is Planner.DYNAMIC:
            if topomap.record_failure(believed, landmark):
                record.deleted.append((believed, landmark))
            yield from _return_to(robot, memory[believed], believed, config)
            new_plan = topomap.shortest_path(believed, goal)
            record.replans += 1
            if new_plan is not None and new_plan != record.plans[-1]:
                record.plans.append(new_plan)
    record.deleted_edges = topomap.n_deleted - deleted_before
    return record


def run_lockstep(
    episodes: Sequence[Generator[Request, Any, Any]],
    controller: LocalController,
    keys: Sequence[int] | None = None,
) -> list[Any]:
    """Drive episode generators together, batching their requests; returns their results."""
    keys = list(range(len(episodes))) if keys is None else list(keys)
    results: list[Any] = [None] * len(episodes)
    pending: dict[int, Request] = {}

    def advance(i: int, answer: Any) -> None:
        try:
            pending[i] = episodes[i].send(answer)
        except StopIteration as stop:
            pending.pop(i, None)
            results[i] = stop.value

    for i in range(len(episodes)):
        advance(i, None)
    while pending:
        ids = sorted(pending)
        acts = [i for i in ids if isinstance(pending[i], ActRequest)]
        reaches = [i for i in ids if isinstance(pending[i], ReachRequest)]
        landmarks = [i for i in ids if isinstance(pending[i], LandmarkRequest)]
        answers: dict[int, Any] = {}
        by_generator: dict[int, list[int]] = {}
        for i in landmarks:
            by_generator.setdefault(id(pending[i].generator), []).append(i)
        for rows in by_generator.values():
            generator = pending[rows[0]].generator
            patches = np.stack([pending[i].patch.reshape(9) for i in rows])
            views = generator.views(
                np.repeat(patches, N_DIRECTIONS, axis=0),
                np.tile(np.arange(N_DIRECTIONS), len(rows)),
                z=np.concatenate([pending[i].z for i in rows]),
            )
            panoramas = views.reshape(len(rows), N_DIRECTIONS, *views.shape[1:])
            answers.update(zip(rows, panoramas, strict=True))
        if acts and isinstance(controller, StateController):
            states = np.array([pending[i].state for i in acts], dtype=np.float32)
            goal_states = np.array([pending[i].goal_state for i in acts], dtype=np.float32)
            actions = controller.act_from_states(states, goal_states, [keys[i] for i in acts])
            answers.update(zip(acts, (int(a) for a in actions), strict=True))
        elif acts and isinstance(controller, CellController):
            cells = [pending[i].cell for i in acts]
            goal_cells = [pending[i].goal_cell for i in acts]
            # the continuous env's states carry a velocity: only there is a tile not yet reached
            continuous = len(pending[acts[0]].state) == 4
            states = [pending[i].state[:2] for i in acts]
            positions = np.array(states, dtype=np.float64) if continuous else None
            actions = controller.act_from_cells(
                cells, goal_cells, [keys[i] for i in acts], positions
            )
            answers.update(zip(acts, (int(a) for a in actions), strict=True))
        elif acts:
            obs = np.stack([pending[i].observation for i in acts])
            goals = np.stack([pending[i].goal for i in acts])
            actions = controller.act(obs, goals, [keys[i] for i in acts])
            answers.update(zip(acts, (int(a) for a in actions), strict=True))
        if reaches:
            obs = np.stack([pending[i].observation for i in reaches])
            goals = np.stack([pending[i].goal for i in reaches])
            probs = controller.reach_probability(obs, goals, [keys[i] for i in reaches])
            if probs is None:
                raise RoughnavError(
                    "reach signal 'pred' needs a controller with a reach head; "
                    "this controller has none: use the oracle reach signal"
                )
            answers.update(zip(reaches, (float(p) for p in probs), strict=True))
        for i in ids:
            advance(i, answers[i])
    return results
