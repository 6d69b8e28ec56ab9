"""Stage graphs (``pipelines/*.yaml``): which stage consumes which outputs, and by what code."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from roughnav.errors import RoughnavError
from roughnav.pipeline.fingerprint import subpackages

#: Stages the study expander knows how to fill with units.
KNOWN_STAGES = ("collect", "train-cvae", "train", "evaluate", "report")


class _Stage(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    run: str
    consumes: list[str] = []
    code: list[str] = []
    description: str = ""
    tolerates_failed_inputs: bool = False


class _Pipeline(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    stages: list[_Stage]


@dataclass(frozen=True)
class Stage:
    """One stage: its function ('module:function') and the stages it consumes."""

    name: str
    run: str
    consumes: tuple[str, ...]
    description: str
    code: tuple[str, ...] = ()
    """roughnav subpackages whose source the stage's numbers depend on (hashed into keys)."""
    tolerates_failed_inputs: bool = False
    """Runs once its inputs are finished or failed (a report that lists what is missing)."""


@dataclass(frozen=True)
class Pipeline:
    """A validated stage graph in topological order."""

    name: str
    stages: tuple[Stage, ...]

    @property
    def order(self) -> list[str]:
        """Stage names, producers before consumers."""
        return [s.name for s in self.stages]

    def stage(self, name: str) -> Stage:
        """A stage by name."""
        return next(s for s in self.stages if s.name == name)

    def downstream(self, name: str) -> list[str]:
        """The stage and every stage that consumes it, directly or not."""
        found = {name}
        for stage in self.stages:
            if found & set(stage.consumes):
                found.add(stage.name)
        return [s for s in self.order if s in found]


def load_pipeline(path: str | os.PathLike[str]) -> Pipeline:
    """Read and check a pipeline file: known stages, consumed stages declared earlier."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
        spec = _Pipeline.model_validate(raw)
    except OSError as error:
        raise RoughnavError(f"cannot read pipeline {path}: {error.strerror}") from None
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise RoughnavError(f"{path}: {where}: {first['msg']}") from None
    seen: list[str] = []
    for stage in spec.stages:
        if stage.name not in KNOWN_STAGES:
            allowed = ", ".join(KNOWN_STAGES)
            raise RoughnavError(f"{path}: unknown stage {stage.name!r}: use one of {allowed}")
        for consumed in stage.consumes:
            if consumed not in seen:
                raise RoughnavError(
                    f"{path}: stage {stage.name!r} consumes {consumed!r}, "
                    "which is not declared before it"
                )
        unknown = sorted(set(stage.code) - set(subpackages()))
        if unknown:
            allowed = ", ".join(subpackages())
            raise RoughnavError(
                f"{path}: stage {stage.name!r}: code {unknown[0]!r} is not a roughnav "
                f"subpackage: use {allowed}"
            )
        seen.append(stage.name)
    missing = set(KNOWN_STAGES) - set(seen)
    if missing:
        raise RoughnavError(f"{path}: missing stages {', '.join(sorted(missing))}")
    stages = tuple(
        Stage(
            s.name,
            s.run,
            tuple(s.consumes),
            s.description,
            tuple(s.code),
            s.tolerates_failed_inputs,
        )
        for s in spec.stages
    )
    return Pipeline(spec.name, stages)
