"""The field types every part of a study file uses: strict models, checked maze references
and seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
)

from roughnav.pipeline.registry import (
    check_maze_ref,
)


def _checked_refs(refs: list[str], info: ValidationInfo) -> list[str]:
    """Each reference checked; a ``file:`` path is resolved against the study file's folder
    (the validation context's ``base``) and every file it names is read and checked."""
    base = (info.context or {}).get("base")
    out = []
    for ref in refs:
        if isinstance(ref, str) and ref.startswith("file:") and base is not None:
            ref = "file:" + str(Path(base) / Path(ref.removeprefix("file:")).expanduser())
        check_maze_ref(ref, read_files=True)
        out.append(ref)
    return out


#: Maze references ('SIZE:SEEDS', 'STYLE:SIZE:SEEDS', 'file:PATH'), each checked.
MazeRefs = Annotated[list[str], AfterValidator(_checked_refs)]


#: A seed: a non-negative integer (numpy's generators take no negative seed).
Seed = Annotated[int, Field(ge=0)]


class Strict(BaseModel):
    """Unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)
