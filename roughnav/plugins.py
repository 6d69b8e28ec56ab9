"""Finding a user's own code: declared plug-ins, by ``module:object`` or entry-point group.

A study file names a plug-in (a method, a map-noise kind) either by the name a Python package
registers in an entry-point group (``roughnav.methods``, ``roughnav.noise``), as pytest and
Kedro find their plug-ins, or as ``module:object``. A ``module:object`` is imported (its
module's top-level code runs, as any import does) and then used only if it was declared a
roughnav plug-in of that kind with ``@method_plugin`` or ``@noise_plugin``: a study file can
never make roughnav call an arbitrary function (``subprocess:getoutput``) with its options.
Each plug-in is checked against its protocol before it is called.
"""

from __future__ import annotations

import importlib
import inspect
from importlib.metadata import EntryPoint, entry_points
from typing import Any, TypeVar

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


#: The attribute ``method_plugin`` and ``noise_plugin`` set on what they declare.
PLUGIN_MARK = "__roughnav_plugin__"
#: What each kind of plug-in must provide, as the error says it.
PROTOCOLS = {
    "method": "a method (an object or class with setup(maze, roughmap, panoramas, "
    "train_seed)) or a factory returning one",
    "noise": "a function (grid, q, rng) -> grid",
}
#: Where each kind's entry points are registered.
GROUPS = {"method": "roughnav.methods", "noise": "roughnav.noise"}

T = TypeVar("T")


def _mark(obj: T, kind: str) -> T:
    if isinstance(obj, type):
        setattr(obj, PLUGIN_MARK, kind)
    else:  # object.__setattr__ works on frozen dataclass instances too
        object.__setattr__(obj, PLUGIN_MARK, kind)
    return obj


def method_plugin(obj: T) -> T:
    """Declare a method plug-in: a class or object with ``setup(maze, roughmap, panoramas,
    train_seed)``, or a factory taking the study's ``options`` and returning one."""
    return _mark(obj, "method")


def noise_plugin(function: T) -> T:
    """Declare a map-noise plug-in: a function ``(grid, q, rng) -> grid``."""
    return _mark(function, "noise")


def declared_plugin(ref: str, kind: str) -> Any:
    """The object a ``module:object`` reference names, once it is checked to be a declared
    plug-in of ``kind`` that fits its protocol; a one-line error otherwise."""
    obj = import_object(ref)
    if getattr(obj, PLUGIN_MARK, None) != kind:
        decorator = f"@roughnav.plugins.{kind}_plugin"
        raise RoughnavError(
            f"entry {ref!r} is not a declared roughnav {kind} plug-in: declare "
            f"{PROTOCOLS[kind]} with {decorator}, or register it in the {GROUPS[kind]!r} "
            "entry-point group"
        )
    check_protocol(obj, kind, ref)
    return obj


def check_protocol(obj: Any, kind: str, ref: str) -> None:
    """A one-line error unless ``obj`` fits the plug-in protocol of ``kind``, as far as can
    be told without calling it (a factory's product is checked once it is built)."""
    if kind == "method":
        setup = getattr(obj, "setup", None)
        if setup is not None:
            args = ("self",) * isinstance(obj, type) + ("maze", "roughmap", "panoramas", "seed")
            if not callable(setup) or not _binds(setup, len(args)):
                raise RoughnavError(
                    f"entry {ref!r}: its setup does not take (maze, roughmap, panoramas, "
                    "train_seed)"
                )
            return
    elif kind == "noise" and not (callable(obj) and _binds(obj, 3)):
        raise RoughnavError(f"entry {ref!r} is not {PROTOCOLS['noise']}")
    if not callable(obj):
        raise RoughnavError(f"entry {ref!r} is not {PROTOCOLS[kind]}")


def _binds(function: Any, n: int) -> bool:
    """Whether ``function`` takes ``n`` positional arguments (True when it cannot be told)."""
    try:
        inspect.signature(function).bind(*range(n))
    except TypeError:
        return False
    except ValueError:  # no signature (a builtin)
        return True
    return True
