"""Finding a user's own code: ``module:object`` references and entry-point groups.

A study file names a plug-in (a method, a map-noise kind) either as ``module:object``
(imported, never evaluated) or by the name a Python package registers in an entry-point group
(``roughnav.methods``, ``roughnav.noise``), as pytest and Kedro find their plug-ins.
"""

from __future__ import annotations

import importlib
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from roughnav.errors import RoughnavError


def import_object(ref: str) -> Any:
    """The object named by 'module:attribute' (dotted attributes allowed)."""
    module_name, sep, attribute = ref.partition(":")
    if not sep or not module_name or not attribute:
        raise RoughnavError(f"entry {ref!r} is not 'module:object'")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as error:
        raise RoughnavError(f"entry {ref!r}: cannot import {module_name!r} ({error})") from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise RoughnavError(f"entry {ref!r}: {module_name!r} has no {attribute!r}")
        obj = getattr(obj, part)
    return obj


def group_entry_points(group: str) -> dict[str, EntryPoint]:
    """The entry points installed packages register in ``group``, by name (read afresh: a
    package installed since the last call counts)."""
    return {ep.name: ep for ep in entry_points(group=group)}
