"""Methods of the evaluation protocol, resolved by name from a registry.

A method turns one maze (with its rough map and panoramas) and a training seed into what the
navigator needs: a controller, a landmark generator and the navigator's settings. Later
components (the learned controller, the baselines) register here too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.maze.core import Maze
from roughnav.planning import (
    GroundTruthGenerator,
    LandmarkGenerator,
    LocalController,
    NavigatorConfig,
    Planner,
    RandomController,
    ScriptedController,
    sample_failing_edges,
)
from roughnav.roughmap import RoughMap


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


METHODS: dict[str, Callable[..., Method]] = {
    "random": RandomMethod,
    "scripted": ScriptedMethod,
}


def make_method(name: str, **options: Any) -> Method:
    """A registered method by name, built with its options."""
    if name not in METHODS:
        raise RoughnavError(f"unknown method {name!r}: use one of {', '.join(sorted(METHODS))}")
    return METHODS[name](**options)
