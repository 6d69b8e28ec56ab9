"""Loading study files (``studies/*.yaml``) and applying a profile.

Profiles (``smoke``, ``quick``, ``paper``) are deep-merged over the defaults (dicts merge;
lists, values and a component's whole ``{config, changes}`` entry replace). Every error is
one line naming the file, the key path and what is allowed; nothing runs on an invalid
study. The keys themselves are ``roughnav.pipeline.schema``.
"""

from __future__ import annotations

import os
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Union

import yaml
from pydantic import (
    BaseModel,
    ValidationError,
)

from roughnav.errors import RoughnavError
from roughnav.pipeline.schema import (
    Study,
    StudyFile,
)


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Dicts merge recursively; lists, values, whole components (config + changes) and whole
    search parameters (``type`` + range or choices) replace."""
    out = dict(base)
    for key, value in override.items():
        component = isinstance(value, dict) and ("config" in value or "type" in value)
        if isinstance(value, dict) and isinstance(out.get(key), dict) and not component:
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _fields_at(model: Any, loc: tuple[Any, ...]) -> list[str] | None:
    """The allowed keys of the model found at a location, for 'unknown key' errors."""
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        annotation = model.model_fields[part].annotation if part in model.model_fields else None
        model = _model_in(annotation)
    return sorted(model.model_fields) if model is not None else None


def _model_in(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (list, dict, Union, types.UnionType, Annotated):
        for arg in typing.get_args(annotation):
            found = _model_in(arg)
            if found is not None:
                return found
    return None


def _present(doc: Any, loc: tuple[Any, ...]) -> bool:
    for part in loc:
        if isinstance(doc, dict) and part in doc:
            doc = doc[part]
        elif isinstance(doc, list) and isinstance(part, int) and part < len(doc):
            doc = doc[part]
        else:
            return False
    return True


def _one_line(error: ValidationError, where: str, file: StudyFile | None = None) -> str:
    first = error.errors()[0]
    loc = tuple(first["loc"])
    path = ".".join(str(p) for p in loc) or "(top level)"
    if file is not None:  # name the key where it is written: a profile's override or the study
        profile = where.rsplit("(profile ", 1)[-1].rstrip(")")
        override = file.profiles.get(profile, {})
        prefix = f"profiles.{profile}" if _present(override, loc[:1]) else "study"
        path = f"{prefix}.{path}"
    if first["type"] == "extra_forbidden":
        allowed = _fields_at(Study, loc[:-1]) if file is not None else None
        hint = f"; allowed: {', '.join(allowed)}" if allowed else ""
        return f"{where}: {path}: unknown key{hint}"
    message = first["msg"].removeprefix("Value error, ")
    if first["type"] not in ("value_error", "assertion_error"):
        message += f" (got {first.get('input')!r})"
    return f"{where}: {path}: {message}"


def load_study_file(path: str | os.PathLike[str]) -> StudyFile:
    """Read and check a study file's outer shape."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as error:
        raise RoughnavError(f"cannot read study file {path}: {error.strerror}") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark else ""
        raise RoughnavError(f"{path}:{line} is not valid YAML") from None
    if not isinstance(raw, dict):
        raise RoughnavError(f"{path}: a study file is a mapping with 'study' and 'profiles'")
    try:
        return StudyFile.model_validate(raw)
    except ValidationError as error:
        raise RoughnavError(_one_line(error, str(path))) from None


def resolve_study(path: str | os.PathLike[str], profile: str | None = None) -> Study:
    """The study of a file with a profile applied (default: the file's default_profile)."""
    file = load_study_file(path)
    profile = profile or file.default_profile
    if profile not in file.profiles:
        allowed = ", ".join(file.profiles)
        raise RoughnavError(f"{path}: unknown profile {profile!r}: use one of {allowed}")
    merged = deep_merge(file.study, file.profiles[profile])
    merged["profile"] = profile
    where = f"{path} (profile {profile})"
    try:
        return Study.model_validate(merged, context={"base": Path(path).resolve().parent})
    except ValidationError as error:
        raise RoughnavError(_one_line(error, where, file)) from None
    except RoughnavError as error:
        raise RoughnavError(f"{where}: {error}") from None


def study_profiles(path: str | os.PathLike[str]) -> list[str]:
    """The profiles a study file defines."""
    return list(load_study_file(path).profiles)
