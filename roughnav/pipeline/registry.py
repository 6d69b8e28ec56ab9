"""What a study file names, resolved from registries: methods, maze sources, component configs.

Methods: the evaluation registry (``roughnav.evaluation.METHODS``), then the
``roughnav.methods`` Python entry-point group, then a ``module:object`` given as ``entry`` in
the study file that its module declares a plug-in (``roughnav.plugins.method_plugin``). Maze
sources: ``SIZE:SEEDS`` (labmaze) and ``file:PATH`` (a DeepMind Lab text file).
Map-noise kinds: ``roughnav.roughmap.NoiseKind``.
"""

from __future__ import annotations

import dataclasses
import glob
import inspect
import types
import typing
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from roughnav.baselines.her import HER_CONFIGS, HERConfig
from roughnav.baselines.mapplanner import MAP_PLANNER_CONFIGS, MapPlannerConfig
from roughnav.env_kind import EnvKind
from roughnav.errors import RoughnavError
from roughnav.evaluation import METHODS, REGISTRY, Method
from roughnav.learned.controller import CONTROLLER_CONFIGS, ControllerConfig
from roughnav.learned.cvae import CVAE_CONFIGS, CVAEConfig
from roughnav.maze import Maze, read_dmlab
from roughnav.maze.specs import generated_mazes, parse_generated_ref
from roughnav.plugins import check_protocol, declared_plugin, group_entry_points

#: Named configs of every trainable component.
COMPONENT_CONFIGS: dict[str, dict[str, Any]] = {
    "cvae": CVAE_CONFIGS,
    "controller": CONTROLLER_CONFIGS,
    "her": HER_CONFIGS,
    "map-planner": MAP_PLANNER_CONFIGS,
}
#: The config class of every trainable component (what its named configs are).
CONFIG_CLASSES: dict[str, type] = {
    "cvae": CVAEConfig,
    "controller": ControllerConfig,
    "her": HERConfig,
    "map-planner": MapPlannerConfig,
}
ENTRY_POINT_GROUP = "roughnav.methods"


@dataclass(frozen=True)
class MethodKind:
    """What a method needs trained before it can be evaluated."""

    components: tuple[str, ...] = ()
    """Trained components, in training order."""
    pred: bool = False
    """The controller trains its reach head."""


@cache
def _entry_point_methods() -> dict[str, Any]:
    return group_entry_points(ENTRY_POINT_GROUP)


def method_kind(name: str, entry: str | None = None) -> MethodKind:
    """The kind of a registry method or plug-in; a one-line error if it cannot be resolved."""
    if entry is not None:
        _user_factory(entry)
        return MethodKind()
    if name in REGISTRY:
        return MethodKind(REGISTRY[name].trains, REGISTRY[name].pred)
    if name in _entry_point_methods():
        return MethodKind()
    known = sorted(set(METHODS) | set(_entry_point_methods()))
    raise RoughnavError(
        f"unknown method {name!r}: use one of {', '.join(known)}, or give entry: 'module:object'"
    )


def plugin_code(name: str, entry: str | None = None) -> dict[str, str]:
    """The code digest of a plug-in method's module ({module: sha256}; {} for roughnav's own
    methods), keyed into its evaluate units so that editing the plug-in recomputes them."""
    from roughnav.pipeline.fingerprint import module_digest

    if entry is None and name in METHODS:
        return {}
    if entry is None:
        entry = _entry_point_methods()[name].value
    module = entry.partition(":")[0]
    return {module: module_digest(entry)}


def noise_code(kind: str) -> dict[str, str]:
    """The code digest of a plug-in noise kind's module ({} for a built-in kind), keyed into
    the evaluate units that use it."""
    from roughnav.pipeline.fingerprint import module_digest
    from roughnav.roughmap import plugin_module

    module = plugin_module(kind)
    return {} if module is None else {module: module_digest(f"{module}:")}


def _user_factory(entry: str) -> Any:
    """What builds a declared method plug-in (``roughnav.plugins.method_plugin``): the
    object itself (options ignored), or the class or factory called with the options."""
    return _as_factory(declared_plugin(entry, "method"))


def _as_factory(obj: Any) -> Any:
    if hasattr(obj, "setup") and not isinstance(obj, type):
        return lambda **options: obj
    return obj


def _entry_point_factory(name: str) -> Any:
    """What builds an installed method plug-in (a ``roughnav.methods`` entry point), once it
    fits the protocol."""
    entry = _entry_point_methods()[name]
    obj = entry.load()
    check_protocol(obj, "method", entry.value)
    return _as_factory(obj)


def _check_options(factory: Any, options: dict[str, Any], label: str) -> None:
    """A one-line error if the factory does not take these options, or one has the wrong
    type for its annotation (its own errors rise when it is called)."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin or C callable: nothing to check up front
        return
    try:
        signature.bind_partial(**options)
    except TypeError as error:
        raise RoughnavError(f"method {label!r}: bad options {sorted(options)}: {error}") from None
    try:
        hints = typing.get_type_hints(factory)
    except Exception:  # noqa: BLE001 - annotations that do not resolve: nothing to check
        return
    for key, value in options.items():
        if key in hints:
            _check_type(hints[key], value, f"method {label!r}: option {key}")


def _check_type(annotation: Any, value: Any, what: str) -> None:
    """A one-line error unless value validates against a simple annotation (numbers,
    strings, booleans, their unions and lists); other annotations are left to the factory."""
    from pydantic import TypeAdapter, ValidationError

    if annotation is Any or not _simple(annotation):
        return
    try:
        TypeAdapter(annotation).validate_python(value)
    except ValidationError as error:
        message = error.errors()[0]["msg"]
        raise RoughnavError(f"{what} {value!r}: {message[0].lower()}{message[1:]}") from None


def _simple(annotation: Any) -> bool:
    if annotation in (int, float, str, bool, type(None)):
        return True
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType, list, tuple):
        return all(_simple(a) for a in typing.get_args(annotation) if a is not Ellipsis)
    return False


#: Registry methods that run under a planner: their navigator settings are options too.
PLANNING_METHODS = tuple(name for name, spec in REGISTRY.items() if spec.planner)


def check_method_options(
    name: str,
    entry: str | None,
    options: dict[str, Any],
    label: str,
    env: str = EnvKind.DISCRETE.value,
    navigator: str | None = None,
) -> None:
    """A one-line error unless the method takes these options, with these types (the
    navigator settings of a planning method included), checked before anything runs."""
    from roughnav.evaluation.methods import navigator_for

    options = dict(options)
    spec = REGISTRY.get(name) if entry is None else None
    if spec is not None and spec.planner:
        try:
            navigator_for(env, options, profile=navigator)  # takes its keys out
        except (RoughnavError, TypeError, ValueError) as error:
            raise RoughnavError(f"method {label!r}: {error}") from None
    if spec is not None and spec.config_options:  # fields of its component's config
        hints = typing.get_type_hints(CONFIG_CLASSES[spec.trains[0]])
        for key in [k for k in options if k in spec.config_options]:
            value = options.pop(key)
            if key in hints:
                _check_type(hints[key], value, f"method {label!r}: option {key}")
        unknown = sorted(set(options) - {"checkpoint", "name"})
        if unknown:
            allowed = ", ".join(spec.config_options)
            raise RoughnavError(f"method {label!r}: unknown option {unknown[0]!r}: use {allowed}")
    _check_options(_factory(name, entry), options, label)


def _factory(name: str, entry: str | None) -> Any:
    """What builds a method, resolved without calling it."""
    if entry is not None:
        return _user_factory(entry)
    if name in METHODS:
        return METHODS[name]
    if name in _entry_point_methods():
        return _entry_point_factory(name)
    method_kind(name)  # raises the one-line error naming the known methods
    raise AssertionError  # pragma: no cover


def build_method(
    name: str,
    entry: str | None,
    label: str,
    options: dict[str, Any],
    env: str = EnvKind.DISCRETE.value,
    checkpoints: dict[str, Any] | None = None,
    navigator: str | None = None,
) -> Method:
    """The evaluation method of a method spec in an env: the one builder of the CLI and the
    pipeline. ``checkpoints`` maps a trained component (controller, cvae, her, map-planner) to
    its checkpoint, or to {training seed: checkpoint}; navigator settings in ``options``
    (navigator, planner, reach_signal, steps_per_landmark, max_failures, persist_deletions,
    landmark_z, retry_epsilon, wall_cost) get the named ``navigator`` (the study's; a method's own
    ``navigator`` option wins) or the env's defaults
    (``roughnav.evaluation.methods.navigator_for``)."""
    from roughnav.evaluation.methods import navigator_for

    options = dict(options)
    checkpoints = checkpoints or {}
    spec = REGISTRY.get(name) if entry is None else None
    learned = spec is not None and "controller" in spec.trains
    if (
        spec is not None
        and spec.planner
        and (learned or not hasattr(options.get("navigator"), "planner"))
    ):
        options["navigator"] = navigator_for(env, options, profile=navigator)
    if learned:
        options["controller"] = checkpoints.get("controller", options.get("controller"))
        options["cvae"] = checkpoints.get("cvae", options.get("cvae"))
    if spec is not None and spec.checkpoint in checkpoints:
        options["checkpoint"] = checkpoints[spec.checkpoint]
    factory = _factory(name, entry)
    _check_options(factory, options, label)
    method = factory(**options)
    if not callable(getattr(method, "setup", None)):
        raise RoughnavError(f"method {label!r} does not provide setup(maze, roughmap, ...)")
    if getattr(method, "name", None) != label:
        try:
            method = dataclasses.replace(method, name=label)
        except TypeError:
            object.__setattr__(method, "name", label)
    return method


def _typed(name: str, default: Any, value: Any) -> Any:
    if dataclasses.is_dataclass(default) and isinstance(value, dict):
        return apply_changes(default, value)
    if isinstance(default, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(default, bool):
            raise RoughnavError(f"{name}: expected {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, (int, float)) and default is not None:
        if not isinstance(value, (int, float)):
            raise RoughnavError(f"{name}: expected a number, got {value!r}")
        return float(value) if isinstance(default, float) else value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise RoughnavError(f"{name}: expected a list, got {value!r}")
        return tuple(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise RoughnavError(f"{name}: expected a string, got {value!r}")
    return value


def apply_changes(config: Any, changes: dict[str, Any]) -> Any:
    """A dataclass config with changes, type-checked against the defaults' types."""
    names = {f.name for f in dataclasses.fields(config)}
    typed = {}
    for key, value in changes.items():
        if key not in names:
            raise RoughnavError(f"unknown key {key!r}: use one of {', '.join(sorted(names))}")
        typed[key] = _typed(key, getattr(config, key), value)
    try:
        return dataclasses.replace(config, **typed)
    except TypeError as error:
        raise RoughnavError(str(error)) from None


def component_config(component: str, name: str, changes: dict[str, Any] | None = None) -> Any:
    """A component's named config with changes."""
    configs = COMPONENT_CONFIGS[component]
    if name not in configs:
        raise RoughnavError(f"unknown {component} config {name!r}: use one of {', '.join(configs)}")
    return apply_changes(configs[name], changes or {})


def check_component_changes(component: str, name: str | None, changes: dict[str, Any]) -> None:
    """Raise if a config name or its changes are bad (a default config when name is None)."""
    configs = COMPONENT_CONFIGS[component]
    component_config(component, name or next(iter(configs)), changes)


def check_maze_ref(ref: str, read_files: bool = False) -> None:
    """Raise unless ref is 'SIZE:SEEDS' with a valid size or 'file:PATH' (with
    ``read_files``, every file it names is read and checked as a maze)."""
    resolve_maze_ref(ref, read_files=read_files, build=False)


def maze_files(ref: str) -> list[Path]:
    """The files of a ``file:PATH`` reference (PATH may be a glob, in sorted order); [] for a
    labmaze reference. A glob that matches nothing, or a missing file, is an error."""
    if not isinstance(ref, str) or not ref.startswith("file:"):
        return []
    pattern = ref.removeprefix("file:")
    if any(c in pattern for c in "*?["):
        matches = sorted(Path(p) for p in glob.glob(pattern))
        if not matches:
            raise RoughnavError(f"maze {ref!r}: no file matches {pattern!r}")
        return matches
    return [Path(pattern)]


def resolve_maze_ref(ref: str, read_files: bool = True, build: bool = True) -> list[Maze]:
    """The mazes of one reference: 'SIZE:SEEDS' (labmaze), 'STYLE:SIZE:SEEDS' (style
    labmaze or paper) or 'file:PATH' (``read_files``: read them; ``build``: generate the
    others, else only check the reference)."""
    if not isinstance(ref, str):
        raise RoughnavError(f"maze {ref!r} is not a string 'SIZE:SEEDS' or 'file:PATH'")
    if ref.startswith("file:"):
        return [read_dmlab(path) for path in maze_files(ref)] if read_files else []
    if not build:
        parse_generated_ref(ref)
        return []
    return generated_mazes(ref)


def maze_specs(ref: str) -> list[tuple]:
    """A generated reference's mazes as ``(size, seed)`` (labmaze) or ``(size, seed, style)``
    specs, as the CVAE's view datasets store them."""
    style, size, seeds = parse_generated_ref(ref)
    return [(size, s) if style == "labmaze" else (size, s, style) for s in seeds]


def cvae_maze_specs(refs: list[str]) -> list[tuple]:
    """The CVAE data's mazes as (size, seed) or (size, seed, style): generated mazes only."""
    out: list[tuple] = []
    for ref in refs:
        if isinstance(ref, str) and ref.startswith("file:"):
            raise RoughnavError(
                f"cvae_data maze {ref!r}: the CVAE's data is drawn from generated mazes "
                "(SIZE:SEEDS or STYLE:SIZE:SEEDS), not files"
            )
        out.extend(maze_specs(ref))
    return out


def count_mazes(refs: list[str]) -> int:
    """How many mazes the references name, without building them."""
    total = 0
    for ref in refs:
        if isinstance(ref, str) and ref.startswith("file:"):
            total += len(maze_files(ref))
        else:
            total += len(parse_generated_ref(ref)[2])
    return total


def resolve_mazes(refs: list[str]) -> list[Maze]:
    """The mazes of several references, in order."""
    return [m for ref in refs for m in resolve_maze_ref(ref)]
