"""Baseline configs (frozen dataclasses) to plain dicts for checkpoints and back."""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any, TypeVar

from roughnav.errors import RoughnavError

T = TypeVar("T")


def config_to_dict(config: Any) -> dict[str, Any]:
    """asdict with tuples as lists."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}


def config_from_dict(cls: type[T], d: dict[str, Any], what: str) -> T:
    """Inverse of config_to_dict; unknown keys are an error naming ``what``."""
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise RoughnavError(f"unknown {what} config keys: {', '.join(unknown)}")
    typed = {k: tuple(v) if isinstance(known[k].default, tuple) else v for k, v in d.items()}
    return cls(**typed)
