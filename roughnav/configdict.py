"""Named configs (frozen dataclasses) to plain dicts for checkpoints, keys and tracking, and
back: one strict round trip for every component's config (CVAE, controller, HER, Map
Planner)."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

from roughnav.errors import RoughnavError

T = TypeVar("T")


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config as plain data: nested configs as dicts, tuples as lists."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return plain(config)


def config_from_dict(
    cls: type[T], d: dict[str, Any], what: str, retired: tuple[str, ...] = ()
) -> T:
    """The inverse of ``config_to_dict``: nested configs and tuples rebuilt; a key the config
    does not have is a one-line error naming ``what`` (``retired``: keys an older roughnav
    wrote that are dropped)."""
    known = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    data = {k: v for k, v in d.items() if k not in retired}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise RoughnavError(
            f"unknown {what} config key(s) {', '.join(unknown)}: use {', '.join(known)}"
        )
    typed = {}
    for key, value in data.items():
        default = known[key].default
        if known[key].default_factory is not dataclasses.MISSING:
            default = known[key].default_factory()
        if dataclasses.is_dataclass(default) and isinstance(value, dict):
            value = config_from_dict(type(default), value, f"{what} {key}")
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        typed[key] = value
    return cls(**typed)
