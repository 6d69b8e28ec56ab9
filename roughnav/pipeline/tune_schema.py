"""The ``tune:`` section of a study file: an Optuna search over component fields of one
method (``roughnav tune``; ``roughnav.pipeline.tuning`` runs it)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    model_validator,
)

from roughnav.errors import RoughnavError
from roughnav.pipeline.fields import MazeRefs, Seed, Strict
from roughnav.pipeline.registry import (
    COMPONENT_CONFIGS,
    check_component_changes,
)


class SearchParam(Strict):
    """One tuned field: a float or int range, or a list of choices."""

    type: Literal["float", "int", "categorical"]
    """float, int or categorical."""
    low: float | None = None
    """The lower end of a range."""
    high: float | None = None
    """The upper end of a range."""
    step: float | None = None
    """A range's step (a discretised search)."""
    log: bool = False
    """Sample the range on a log scale."""
    choices: list[Any] | None = None
    """The values of a categorical parameter (what a grid visits)."""

    @model_validator(mode="after")
    def _shape(self) -> SearchParam:
        if self.type == "categorical":
            if not self.choices:
                raise ValueError("a categorical parameter needs a non-empty 'choices' list")
            if self.low is not None or self.high is not None:
                raise ValueError("a categorical parameter takes 'choices', not 'low'/'high'")
            return self
        if self.choices is not None:
            raise ValueError(f"a {self.type} range takes 'low' and 'high', not 'choices'")
        if self.low is None or self.high is None or not self.low < self.high:
            raise ValueError(f"a {self.type} range needs 'low' < 'high'")
        if self.log and self.low <= 0:
            raise ValueError("a log range needs 'low' > 0")
        return self

    @property
    def values(self) -> list[Any]:
        """Every value a grid visits (categorical choices only)."""
        return list(self.choices or [])


class TuneObjective(Strict):
    """What a trial scores: the paper's one-step success, or navigation success."""

    kind: Literal["one_step_success", "navigation"] = "one_step_success"
    """one_step_success: the final one-step success with generated goals of the controller's
    training (its 50 sampled one-step tasks, Appendix D); navigation: mean success at
    ``distances`` on ``mazes``."""
    distances: list[Annotated[int, Field(gt=0)]] = [1, 5, 10]
    """The distances of the navigation objective."""
    mazes: MazeRefs = []
    """Validation mazes for navigation (default: each group's evaluation mazes)."""


class TuneSampler(Strict):
    """Optuna's sampler: seeded TPE by default; a grid for a list of values; random."""

    kind: Literal["tpe", "grid", "random"] = "tpe"
    """Optuna's sampler: tpe, grid or random."""
    seed: Seed = 0
    """The sampler's seed."""


class TunePruner(Strict):
    """Optuna's pruner over the trial's intermediate one-step success."""

    kind: Literal["median", "threshold", "none"] = "median"
    """median, threshold or none."""
    n_startup_trials: Annotated[int, Field(ge=0)] = 2
    """Trials that are never pruned (median)."""
    n_warmup_steps: Annotated[int, Field(ge=0)] = 0
    """Training steps before a trial may be pruned."""
    lower: float | None = None
    """threshold: prune when an intermediate value is below this."""

    @model_validator(mode="after")
    def _lower(self) -> TunePruner:
        if self.kind == "threshold" and self.lower is None:
            raise ValueError("the threshold pruner needs 'lower'")
        return self


class Tune(Strict):
    """The ``tune:`` section: an Optuna search over component fields of one method."""

    method: str | None = None
    """The study method whose components a trial changes (default: the first trained one)."""
    space: dict[str, SearchParam]
    """'component.field' -> its range or choices, e.g. controller.relabel_proportion."""
    objective: TuneObjective = TuneObjective()
    """What a trial scores."""
    direction: Literal["maximize", "minimize"] = "maximize"
    """maximize or minimize the objective."""
    n_trials: Annotated[int, Field(gt=0)] = 8
    """Trials to complete or prune (earlier invocations' trials count)."""
    seeds_per_trial: Annotated[int, Field(gt=0)] = 3
    """Training seeds a trial trains; its value is their mean."""
    sampler: TuneSampler = TuneSampler()
    """Optuna's sampler."""
    pruner: TunePruner = TunePruner()
    """Optuna's pruner."""
    heartbeat_s: Annotated[float, Field(gt=0)] = 10.0
    """How often a running trial says it is alive."""
    grace_s: Annotated[float, Field(gt=0)] = 60.0
    """A running trial silent this long (or whose process on this host is gone) is failed
    and retried."""
    max_retry: Annotated[int, Field(ge=0)] = 3
    """How often a failed trial is retried with the same values."""

    @model_validator(mode="after")
    def _space(self) -> Tune:
        if not self.space:
            raise ValueError("space: give at least one 'component.field'")
        for key, param in self.space.items():
            component, _, name = key.partition(".")
            if not name or component not in COMPONENT_CONFIGS:
                allowed = ", ".join(f"{c}.FIELD" for c in COMPONENT_CONFIGS)
                raise ValueError(f"space: {key!r} is not 'component.field' ({allowed})")
            sample = param.values[0] if param.type == "categorical" else param.low
            if param.type == "int":
                sample = int(sample)
            try:
                check_component_changes(component, None, {name: sample})
            except (RoughnavError, ValueError, TypeError) as error:
                raise ValueError(f"space: {key!r}: {error}") from None
        if self.sampler.kind == "grid":
            ranges = [k for k, p in self.space.items() if p.type != "categorical"]
            if ranges:
                raise ValueError(
                    f"sampler: grid needs 'choices' for every parameter; {ranges[0]!r} is a range"
                )
        return self
