"""Imprecise rough maps, seeded (paper Section 5.3 and Appendix E).

Kinds:
- ``flip`` (Section 5.3, the main noise): a proportion q of positions is sampled and each
  sampled position is flipped with probability 0.5.
- ``wall-to-corridor`` (Appendix E, scenario 1): a proportion q of wall positions become
  fake corridors.
- ``corridor-to-wall`` (scenario 2): a proportion q of corridor positions become fake walls.
- ``mixed`` (scenario 3): a proportion q of the wall positions and a proportion q of the
  corridor positions are both flipped.

Positions are the interior of the grid: the outer border is always wall in a labmaze or
DeepMind Lab maze, and a hole in it would only open the map onto nothing.

A user's own kind plugs in by name: ``module:function``, or a name a package registers in the
``roughnav.noise`` entry-point group. The function takes the same ``(grid, q, rng)`` as the
built-in kinds and returns the noisy grid; it must keep the grid's shape, its 0/1 values and
its wall border.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.roughmap.roughmap import FREE, OCCUPIED, RoughMap


class NoiseKind(StrEnum):
    """The map-noise kinds."""

    FLIP = "flip"
    WALL_TO_CORRIDOR = "wall-to-corridor"
    CORRIDOR_TO_WALL = "corridor-to-wall"
    MIXED = "mixed"


ENTRY_POINT_GROUP = "roughnav.noise"


def parse_noise_kind(name: str) -> NoiseKind | str:
    """A built-in NoiseKind from its name, a plug-in's name as given (``module:function`` or
    a ``roughnav.noise`` entry point), or a one-line error listing the allowed names."""
    try:
        return NoiseKind(name)
    except ValueError:
        pass
    noise_function(name)  # imports a plug-in, or says what is allowed
    return name


def noise_function(kind: str) -> NoiseFn:
    """The function of a noise kind: built-in, ``module:function``, or a ``roughnav.noise``
    entry point; a one-line error naming the kind and what is allowed otherwise."""
    from roughnav.plugins import check_protocol, declared_plugin, group_entry_points

    if kind in NOISE_FUNCTIONS:
        return NOISE_FUNCTIONS[kind]
    plugins = group_entry_points(ENTRY_POINT_GROUP)
    if kind in plugins:
        function = plugins[kind].load()
        check_protocol(function, "noise", plugins[kind].value)
        return function
    if ":" in kind:
        return declared_plugin(kind, "noise")
    allowed = ", ".join([k.value for k in NoiseKind] + sorted(plugins))
    raise RoughnavError(
        f"unknown noise kind {kind!r}: use one of {allowed}, or a declared 'module:function'"
    )


def plugin_module(kind: str) -> str | None:
    """The module of a plug-in noise kind ('module:function' or an entry point's), None for
    a built-in kind."""
    from roughnav.plugins import group_entry_points

    if kind in NOISE_FUNCTIONS:
        return None
    plugins = group_entry_points(ENTRY_POINT_GROUP)
    ref = plugins[kind].value if kind in plugins else kind
    return ref.partition(":")[0]


def _checked(kind: str, grid: np.ndarray, out: np.ndarray) -> np.ndarray:
    """A plug-in's grid, or a one-line error naming what it broke."""
    out = np.asarray(out)
    if out.shape != grid.shape:
        raise RoughnavError(f"noise kind {kind!r} returned shape {out.shape}, not {grid.shape}")
    if not np.isin(out, (FREE, OCCUPIED)).all():
        raise RoughnavError(f"noise kind {kind!r} returned values other than {FREE} and {OCCUPIED}")
    border = ~_interior_mask(grid.shape)
    if (out[border] != grid[border]).any():
        raise RoughnavError(f"noise kind {kind!r} changed the map's border (it stays wall)")
    return out.astype(grid.dtype)


def check_proportion(q: float) -> float:
    """Return q if it lies in [0, 1], else a one-line error."""
    if not (isinstance(q, (int, float)) and 0.0 <= float(q) <= 1.0):
        raise RoughnavError(f"noise proportion {q!r} is outside [0, 1]")
    return float(q)


def _interior_mask(shape: tuple[int, int]) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    mask[1:-1, 1:-1] = True
    return mask


def _sample(candidates: np.ndarray, q: float, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random round(q * n) subset of the candidate flat indices."""
    k = int(round(q * len(candidates)))
    return rng.choice(candidates, size=k, replace=False) if k else candidates[:0]


def _flip(grid: np.ndarray, q: float, rng: np.random.Generator) -> np.ndarray:
    candidates = np.flatnonzero(_interior_mask(grid.shape))
    sampled = _sample(candidates, q, rng)
    flipped = sampled[rng.random(len(sampled)) < 0.5]
    out = grid.copy().ravel()
    out[flipped] ^= 1
    return out.reshape(grid.shape)


def _convert(grid: np.ndarray, q: float, rng: np.random.Generator, src: int) -> np.ndarray:
    candidates = np.flatnonzero(_interior_mask(grid.shape) & (grid == src))
    out = grid.copy().ravel()
    out[_sample(candidates, q, rng)] = 1 - src
    return out.reshape(grid.shape)


def _mixed(grid: np.ndarray, q: float, rng: np.random.Generator) -> np.ndarray:
    interior = _interior_mask(grid.shape)
    walls = _sample(np.flatnonzero(interior & (grid == OCCUPIED)), q, rng)
    corridors = _sample(np.flatnonzero(interior & (grid == FREE)), q, rng)
    out = grid.copy().ravel()
    out[walls] = FREE
    out[corridors] = OCCUPIED
    return out.reshape(grid.shape)


NoiseFn = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]

#: Registry of noise functions by kind; each maps (grid, q, rng) to a new grid.
NOISE_FUNCTIONS: dict[str, NoiseFn] = {
    NoiseKind.FLIP: _flip,
    NoiseKind.WALL_TO_CORRIDOR: lambda g, q, rng: _convert(g, q, rng, OCCUPIED),
    NoiseKind.CORRIDOR_TO_WALL: lambda g, q, rng: _convert(g, q, rng, FREE),
    NoiseKind.MIXED: _mixed,
}


def noisy_patches(patches: np.ndarray, p: float, rng: np.random.Generator) -> np.ndarray:
    """Flattened 3x3 patches with each entry flipped with probability p (map-noise
    augmentation): the flip kind at proportion q gets a patch entry wrong with
    probability q / 2, so p = 0.05 mirrors flip 0.1."""
    p = check_proportion(p)
    patches = np.asarray(patches)
    if p == 0:
        return patches
    flips = rng.random(patches.shape) < p
    return np.where(flips, 1 - patches, patches).astype(patches.dtype)


def add_noise(
    roughmap: RoughMap, q: float, kind: str = NoiseKind.FLIP, seed: int | np.random.Generator = 0
) -> RoughMap:
    """A noisy copy of a rough map: kind at proportion q, seeded."""
    q = check_proportion(q)
    kind = parse_noise_kind(str(kind))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    grid = np.array(roughmap.occupancy)
    if kind in NOISE_FUNCTIONS:
        return RoughMap(NOISE_FUNCTIONS[kind](grid, q, rng))
    return RoughMap(_checked(kind, grid, noise_function(kind)(grid.copy(), q, rng)))
