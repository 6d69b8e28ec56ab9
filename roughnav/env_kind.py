"""The two kinds of env every part of roughnav runs in: tile moves or continuous control."""

from __future__ import annotations

from enum import StrEnum

from roughnav.errors import RoughnavError


class EnvKind(StrEnum):
    """``discrete``: four moves of one tile; ``continuous``: accelerations under physics."""

    DISCRETE = "discrete"
    CONTINUOUS = "continuous"


#: The env kinds' names, as configs, study files and flags spell them.
ENVS = tuple(kind.value for kind in EnvKind)


def check_env(env: str) -> EnvKind:
    """The env kind a name spells, or a one-line error naming it and what is allowed."""
    try:
        return EnvKind(env)
    except ValueError:
        raise RoughnavError(f"unknown env {env!r}: use one of {', '.join(ENVS)}") from None
