"""Methods of the evaluation protocol, resolved by name from a registry.

A method turns one maze (with its rough map and panoramas) and a training seed into what the
navigator needs: a controller, a landmark generator and the navigator's settings. Later
components (the learned controller, the baselines) register here too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from roughnav.env_kind import EnvKind, check_env
from roughnav.errors import RoughnavError
from roughnav.maze.core import Maze
from roughnav.maze.specs import generated_mazes, parse_generated_ref
from roughnav.planning import (
    GroundTruthGenerator,
    LandmarkGenerator,
    LocalController,
    NavigatorConfig,
    Planner,
    RandomController,
    ReachSignal,
    ScriptedController,
    sample_failing_edges,
)
from roughnav.planning.retrieval import DEFAULT_RETRIEVAL_MAZES, RetrievalConfig
from roughnav.roughmap import RoughMap

Checkpoints = str | tuple[tuple[int, str], ...]
"""One checkpoint, or one per training seed as (seed, path) pairs."""


def per_seed(checkpoints: Checkpoints | dict[int, str], seed: int, method: str) -> str:
    """The checkpoint a training seed evaluates (one file serves a single seed only)."""
    if isinstance(checkpoints, str):
        return checkpoints
    mapping = dict(checkpoints.items() if isinstance(checkpoints, dict) else checkpoints)
    if seed not in mapping:
        raise RoughnavError(
            f"method {method}: no checkpoint for training seed {seed} (have {sorted(mapping)})"
        )
    return mapping[seed]


def as_checkpoints(value: Any) -> Checkpoints:
    """A path, or a {seed: path} mapping, as a hashable Checkpoints value."""
    if isinstance(value, dict):
        return tuple(sorted((int(k), str(v)) for k, v in value.items()))
    return str(value)


NAVIGATOR_SETTINGS = (
    "max_failures",
    "persist_deletions",
    "landmark_z",
    "retry_epsilon",
    "wall_cost",
)
"""The settings a named navigator fixes and a method (or a study's ``navigator_options``)
may override."""

NAVIGATOR_KEYS = (
    "navigator",
    "planner",
    "reach_signal",
    "steps_per_landmark",
    *NAVIGATOR_SETTINGS,
    "budget",
)
"""The method options that set the navigator."""


def _wall_cost(value: Any) -> float:
    """A wall_cost option as a float >= 1, or a one-line error."""
    try:
        cost = float(value)
    except (TypeError, ValueError):
        cost = float("nan")
    if not cost >= 1.0 or isinstance(value, bool):
        raise RoughnavError(
            f"wall_cost {value!r} must be a number >= 1 (the cost of entering a believed wall; "
            "leave it out for the paper's map)"
        )
    return cost


def navigator_for(
    env: str, options: dict[str, Any], planner: str = "dynamic", profile: str | None = None
) -> NavigatorConfig:
    """The navigator settings of a method in an env, taking its keys out of ``options``.

    ``options["navigator"]`` (else ``profile``) names a navigator of ``NAVIGATOR_PROFILES``
    (paper, authors) whose settings the other keys override. With none named, the env's
    defaults: one step per landmark and deletion after more than 10 failures for tiles; about
    20 steps per landmark and more than 3 failures for continuous control (the authors' code,
    docs/field-notes.md), deletions kept in a block, z as the CVAE's config has it.
    """
    from roughnav.planning import parse_choice
    from roughnav.planning.navigator import NAVIGATOR_PROFILES, LandmarkZ

    kind = check_env(env)
    continuous = kind == EnvKind.CONTINUOUS
    name = options.pop("navigator", None) or profile
    named: dict[str, Any] = {}
    if name is not None:
        if name not in NAVIGATOR_PROFILES:
            allowed = ", ".join(NAVIGATOR_PROFILES)
            raise RoughnavError(f"unknown navigator {name!r}: use one of {allowed}")
        named = dict(NAVIGATOR_PROFILES[name])
        named["max_failures"] = named["max_failures"][kind]
    custom = bool(set(NAVIGATOR_SETTINGS) & set(options))
    raw_wall_cost = options.pop("wall_cost", named.get("wall_cost"))
    wall_cost = None if raw_wall_cost is None else _wall_cost(raw_wall_cost)
    epsilon = float(options.pop("retry_epsilon", named.get("retry_epsilon", 0.0)))
    if not 0.0 <= epsilon <= 1.0:
        raise RoughnavError(f"retry_epsilon {epsilon} must be in [0, 1]")
    max_failures = int(
        options.pop("max_failures", named.get("max_failures", 3 if continuous else 10))
    )
    if max_failures < 0:
        raise RoughnavError(
            f"max_failures {max_failures} must be >= 0 (0: delete at the first failure)"
        )
    return NavigatorConfig(
        planner=parse_choice(Planner, options.pop("planner", planner), "planner"),
        reach_signal=parse_choice(
            ReachSignal, options.pop("reach_signal", "oracle"), "reach signal"
        ),
        steps_per_landmark=int(options.pop("steps_per_landmark", 20 if continuous else 1)),
        max_failures=max_failures,
        persist_deletions=bool(
            options.pop("persist_deletions", named.get("persist_deletions", True))
        ),
        budget=int(options.pop("budget", 100)),
        landmark_z=parse_choice(
            LandmarkZ,
            str(options.pop("landmark_z", named.get("landmark_z", LandmarkZ.CHECKPOINT))),
            "landmark_z",
        ),
        retry_epsilon=epsilon,
        wall_cost=wall_cost,
        profile=f"{name}+changes" if name and custom else (name or "custom"),
    )


@dataclass(frozen=True)
class MethodSetup:
    """What a method hands the navigator for one maze and training seed."""

    controller: LocalController
    generator: LandmarkGenerator | None
    navigator: NavigatorConfig


class Method(Protocol):
    """A navigation method of the evaluation protocol."""

    name: str

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """Controller, generator and navigator settings for one maze and training seed."""
        ...


@dataclass(frozen=True)
class RandomMethod:
    """The random policy baseline: uniformly random actions for the whole budget."""

    name: str = "random"
    navigator: NavigatorConfig = field(
        default_factory=lambda: NavigatorConfig(planner=Planner.NONE)
    )

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """A random controller seeded by the training seed; no planner."""
        return MethodSetup(RandomController(seed=train_seed), None, self.navigator)


@dataclass(frozen=True)
class ScriptedMethod:
    """The scripted instruments under a planner: an upper bound, not the paper's method.

    ``fail_edges`` is the fraction of the true maze's directed edges on which the scripted
    controller always fails, drawn from the training seed.
    """

    name: str = "scripted"
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    fail_edges: float = 0.0

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """Ground-truth generator and scripted controller on this maze."""
        failing = sample_failing_edges(maze, self.fail_edges, seed=train_seed)
        controller = ScriptedController(maze, panoramas, failing, seed=train_seed)
        return MethodSetup(controller, GroundTruthGenerator(maze, panoramas), self.navigator)


@dataclass(frozen=True)
class LearnedMethod:
    """Our hierarchical method from checkpoints: the CVAE generator and the DQN controller.

    ``our-oracle`` takes the landmark-reached signal from the environment, ``our-pred`` from
    the controller's reach head. The planner setting gives the ablations (open-loop is
    our-2d-map, none is our-no-map). Checkpoints load once and are shared across mazes, so
    the evaluation batches all mazes' episodes into one forward pass.
    """

    name: str
    controller: Checkpoints
    cvae: str | None = None
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    landmarks: str = "cvae"
    """cvae (the method); retrieval (beyond the paper: real views of other mazes' cells whose
    rough-map window matches, ``roughnav.planning.retrieval``); or truth: the maze's true
    panorama at each landmark, an instrument (``GroundTruthGenerator``) that measures the
    controller with perfect imagined goals."""
    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)
    """retrieval: how windows are matched."""
    retrieval_mazes: tuple[str, ...] = DEFAULT_RETRIEVAL_MAZES
    """retrieval: the mazes whose cells are retrieved (the navigated maze is always left out)."""

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """The seed's controller and the generator; the reach signal follows the method's name."""
        path = per_seed(self.controller, train_seed, self.name)
        if self.landmarks == "truth":
            controller, _ = _load_parts(path, None)
            return MethodSetup(controller, GroundTruthGenerator(maze, panoramas), self.navigator)
        if self.landmarks == "retrieval":
            from roughnav.planning.retrieval import retrieval_generator

            controller, _ = _load_parts(path, None)
            key = (self.retrieval_mazes, self.retrieval)
            if key not in _RETRIEVAL:
                mazes = [maze for ref in self.retrieval_mazes for maze in generated_mazes(ref)]
                _RETRIEVAL[key] = retrieval_generator(mazes, self.retrieval)
            index = _RETRIEVAL[key]
            if index.views.shape[1:] != panoramas.shape[1:]:
                raise RoughnavError(
                    f"retrieval views {index.views.shape[1:]} do not match the env's "
                    f"panoramas {panoramas.shape[1:]}"
                )
            return MethodSetup(controller, index.excluding(maze), self.navigator)
        controller, generator = _load_parts(path, self.cvae)
        if generator is None and self.navigator.planner is not Planner.NONE:
            raise RoughnavError(f"method {self.name!r} needs a CVAE checkpoint (--cvae)")
        if generator is not None and hasattr(generator, "with_z"):
            generator = generator.with_z(self.navigator.landmark_z.value)
        return MethodSetup(controller, generator, self.navigator)


_RETRIEVAL: dict[tuple[tuple[str, ...], RetrievalConfig], Any] = {}
"""Built retrieval indices by (maze references, config), shared by every maze of an
evaluation (the navigated maze is left out per maze, not rebuilt)."""

_LOADED: dict[tuple[str, str], Any] = {}
"""Loaded checkpoints by (kind, path), shared by every maze of an evaluation and by every
landmark source (a controller evaluated with CVAE and with retrieved landmarks loads once)."""


def _loaded(kind: str, path: str, load: Callable[[str], Any]) -> Any:
    """The checkpoint at path, loaded once per process."""
    if (kind, path) not in _LOADED:
        _LOADED[kind, path] = load(path)
    return _LOADED[kind, path]


def _load_parts(controller_path: str, cvae_path: str | None) -> tuple[Any, Any]:
    from pathlib import Path

    from roughnav.learned.controller import DQNController, load_controller
    from roughnav.learned.cvae import load_cvae

    for path in (controller_path, cvae_path):
        if path is not None and not Path(path).is_file():
            raise RoughnavError(f"checkpoint {path} does not exist")
    controller = _loaded(
        "controller", controller_path, lambda p: DQNController(load_controller(p).network)
    )
    if cvae_path is None:
        return controller, None
    return controller, _loaded("cvae", cvae_path, lambda p: load_cvae(p).generator())


LANDMARK_SOURCES = ("cvae", "retrieval", "truth")
"""Where our-* methods' landmark panoramas come from: the CVAE (the paper), retrieved real views
of other mazes (beyond the paper), or the true views (an instrument)."""


def _learned(reach: ReachSignal) -> Callable[..., Method]:
    def build(
        controller: Any = None,
        cvae: str | None = None,
        navigator: NavigatorConfig | None = None,
        name: str | None = None,
        landmarks: str = "cvae",
        retrieval_radius: int = 1,
        retrieval_temperature: float = 0.0,
        retrieval_centre_weight: float = 4.0,
        retrieval_mazes: Any = DEFAULT_RETRIEVAL_MAZES,
    ) -> Method:
        if controller is None:
            raise RoughnavError(f"method our-{reach.value} needs a controller checkpoint")
        if landmarks not in LANDMARK_SOURCES:
            allowed = ", ".join(LANDMARK_SOURCES)
            raise RoughnavError(f"unknown landmarks {landmarks!r}: use one of {allowed}")
        if isinstance(retrieval_mazes, str) or not retrieval_mazes:
            raise RoughnavError("retrieval_mazes must be a non-empty list of maze references")
        for ref in retrieval_mazes:
            parse_generated_ref(ref, "retrieval_mazes")
        nav = replace(navigator or NavigatorConfig(), reach_signal=reach)
        return LearnedMethod(
            name or f"our-{reach.value}",
            as_checkpoints(controller),
            cvae and str(cvae),
            nav,
            landmarks,
            RetrievalConfig(
                int(retrieval_radius), float(retrieval_centre_weight), float(retrieval_temperature)
            ),
            tuple(str(ref) for ref in retrieval_mazes),
        )

    return build


_NO_PLANNER = NavigatorConfig(planner=Planner.NONE)


def _checkpoint(path: Any, method: str) -> Checkpoints:
    from pathlib import Path

    if path is None:
        raise RoughnavError(f"method {method} needs a checkpoint (--checkpoint or --train-config)")
    checkpoints = as_checkpoints(path)
    for _, one in checkpoints if isinstance(checkpoints, tuple) else [(0, checkpoints)]:
        if not Path(one).is_file():
            raise RoughnavError(f"checkpoint {one} does not exist")
    return checkpoints


@dataclass(frozen=True)
class HERMethod:
    """The HER baseline from a checkpoint: the SB3 policy driven straight at the goal.

    Greedy by default; ``epsilon`` > 0 evaluates epsilon-greedy (the paper remarks that greedy
    HER can do worse than random in large mazes).
    """

    checkpoint: Checkpoints
    epsilon: float = 0.0
    name: str = "her"
    navigator: NavigatorConfig = _NO_PLANNER

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """The seed's policy as a controller; no planner, the goal panorama as its goal."""
        from roughnav.baselines.her import HERController, load_her

        path = per_seed(self.checkpoint, train_seed, self.name)
        policy = _loaded("her", path, lambda p: load_her(p).policy)
        return MethodSetup(
            HERController(policy, self.epsilon, seed=train_seed), None, self.navigator
        )


@dataclass(frozen=True)
class MapPlannerMethod:
    """Map Planner from a checkpoint, on the true state (the paper's advantage for it).

    In a training maze the landmarks come from the checkpoint's achieved goals; in an unseen
    maze from ``seed_states`` true states of that maze. Planner options override the
    checkpoint's (n_landmarks, clip, heat, ...).
    """

    checkpoint: Checkpoints
    planner_options: tuple[tuple[str, Any], ...] = ()
    name: str = "map-planner"
    navigator: NavigatorConfig = _NO_PLANNER

    def setup(
        self, maze: Maze, roughmap: RoughMap, panoramas: np.ndarray, train_seed: int
    ) -> MethodSetup:
        """A MapPlannerController for this maze (its graph is built here)."""
        from roughnav.baselines.mapplanner import MapPlannerController, load_map_planner

        path = per_seed(self.checkpoint, train_seed, self.name)
        trained = _loaded("map-planner", path, load_map_planner)
        config = replace(trained.config, **dict(self.planner_options))
        pool = trained.pools.get(maze.digest)
        controller = MapPlannerController(trained.network, config, maze, pool, seed=train_seed)
        return MethodSetup(controller, None, self.navigator)


#: Map Planner's planner settings a method's options may override.
MAP_PLANNER_OPTIONS = (
    "n_landmarks",
    "initial_sample",
    "clip",
    "heat",
    "iterations",
    "goal_near",
    "seed_states",
)


def _her(checkpoint: Any = None, epsilon: float = 0.0, name: str = "her") -> Method:
    return HERMethod(_checkpoint(checkpoint, "her"), float(epsilon), name)


def _map_planner(
    checkpoint: Any = None, name: str = "map-planner", **planner_options: Any
) -> Method:
    from dataclasses import fields

    from roughnav.baselines.mapplanner import MapPlannerConfig

    allowed = set(MAP_PLANNER_OPTIONS)
    unknown = sorted(set(planner_options) - allowed)
    if unknown or not allowed <= {f.name for f in fields(MapPlannerConfig)}:
        raise RoughnavError(
            f"unknown map-planner option(s) {', '.join(unknown)}: use {', '.join(sorted(allowed))}"
        )
    options = tuple(sorted(planner_options.items()))
    return MapPlannerMethod(_checkpoint(checkpoint, "map-planner"), options, name)


@dataclass(frozen=True)
class MethodSpec:
    """What a registry method is, in one place: how it is built, what is trained before it is
    evaluated, and which kinds of option it takes. The study harness, its stages and
    ``roughnav evaluate`` all read it."""

    build: Callable[..., Method]
    """Builds the method from its options (their names and types are its signature)."""
    trains: tuple[str, ...] = ()
    """The components trained before it is evaluated, in training order."""
    pred: bool = False
    """Its controller trains the reach head."""
    planner: bool = False
    """It runs under a planner: navigator settings are options too."""
    landmarks: bool = False
    """It takes the landmark options (``landmarks``, ``retrieval_*``, ``landmark_z``)."""
    checkpoint: str | None = None
    """The trained component it loads as its ``checkpoint`` option (a baseline)."""
    config_options: tuple[str, ...] = ()
    """Fields of its component's config it takes as options (Map Planner's planner)."""
    description: str = ""


REGISTRY: dict[str, MethodSpec] = {
    "random": MethodSpec(RandomMethod, description="uniformly random actions, no map"),
    "scripted": MethodSpec(
        ScriptedMethod,
        planner=True,
        description="the scripted instruments under a planner (an upper bound, not a method)",
    ),
    "our-oracle": MethodSpec(
        _learned(ReachSignal.ORACLE),
        trains=("cvae", "controller"),
        planner=True,
        landmarks=True,
        description="the paper's method: CVAE landmarks, double DQN controller, oracle reach",
    ),
    "our-pred": MethodSpec(
        _learned(ReachSignal.PRED),
        trains=("cvae", "controller"),
        pred=True,
        planner=True,
        landmarks=True,
        description="the paper's method with the controller's reach head",
    ),
    "her": MethodSpec(
        _her, trains=("her",), checkpoint="her", description="SB3 DQN with HER on panoramas"
    ),
    "map-planner": MethodSpec(
        _map_planner,
        trains=("map-planner",),
        checkpoint="map-planner",
        config_options=MAP_PLANNER_OPTIONS,
        description="Map Planner on true states",
    ),
}
#: Each registry method's builder, by name.
METHODS: dict[str, Callable[..., Method]] = {name: spec.build for name, spec in REGISTRY.items()}


def make_method(name: str, **options: Any) -> Method:
    """A registered method by name, built with its options."""
    if name not in METHODS:
        raise RoughnavError(f"unknown method {name!r}: use one of {', '.join(sorted(METHODS))}")
    return METHODS[name](**options)
