"""Maze specs as text: 'SIZE:SEEDS' (labmaze) or 'STYLE:SIZE:SEEDS', with one-line errors
naming the flag."""

from __future__ import annotations

from roughnav.errors import RoughnavError


def parse_int_list(text: str, flag: str) -> tuple[int, ...]:
    """'1,5,10' to (1, 5, 10)."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise RoughnavError(f"{flag} {text!r} is not a comma-separated list of integers") from None
    if not values:
        raise RoughnavError(f"{flag} is empty: give comma-separated integers")
    return values


#: The most mazes one reference may name (a study of thousands is a mistake, not a plan).
MAX_SEEDS = 1000


def parse_seed_range(text: str, flag: str) -> tuple[int, ...]:
    """'0-4' or '0,2,5' or '3' to seeds (non-negative, at most ``MAX_SEEDS``)."""
    if "-" in text:
        lo, _, hi = text.partition("-")
        try:
            a, b = int(lo), int(hi)
        except ValueError:
            raise RoughnavError(f"{flag} seeds {text!r} are not LO-HI integers") from None
        if b < a:
            raise RoughnavError(f"{flag} seeds {text!r}: HI is below LO")
        seeds = tuple(range(a, min(b, a + MAX_SEEDS) + 1))
        count = b - a + 1
    else:
        try:
            seeds = tuple(int(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise RoughnavError(
                f"{flag} seeds {text!r} are not LO-HI or comma-separated integers "
                "(for example 0-4 or 0,3)"
            ) from None
        if not seeds:
            raise RoughnavError(f"{flag} has no seeds: give LO-HI or comma-separated integers")
        count = len(seeds)
    if count > MAX_SEEDS:
        raise RoughnavError(
            f"{flag} seeds {text!r} name {count} mazes: at most {MAX_SEEDS} a reference"
        )
    if min(seeds) < 0:
        raise RoughnavError(f"{flag} seeds {text!r}: seeds are non-negative integers")
    return seeds


def parse_maze_spec(
    text: str, flag: str = "--mazes", ref: str | None = None
) -> tuple[int, tuple[int, ...]]:
    """'SIZE:SEEDS' (seeds as LO-HI or a comma list) to (size, seeds); errors name ``ref``
    (the whole reference, style and all) where given, else the text."""
    name = f"{flag} {(text if ref is None else ref)!r}"
    size, sep, seeds = text.partition(":")
    if not sep or not size or not seeds:
        raise RoughnavError(f"{name} is not SIZE:SEEDS (for example 15:0-4 or 13:0,3)")
    try:
        size_value = int(size)
    except ValueError:
        raise RoughnavError(f"{name}: size {size!r} is not an integer") from None
    return size_value, parse_seed_range(seeds, f"{name}:")


def parse_generated_ref(ref: str, flag: str = "maze") -> tuple[str, int, tuple[int, ...]]:
    """(style, size, seeds) of 'SIZE:SEEDS' (labmaze) or 'STYLE:SIZE:SEEDS' (labmaze, paper);
    a one-line error naming the flag for a bad one."""
    from roughnav.maze.generate import STYLES, check_size

    head, sep, rest = str(ref).partition(":")
    style, spec = (head, rest) if sep and head in STYLES else ("labmaze", str(ref))
    size, seeds = parse_maze_spec(spec, flag, str(ref))
    check_size(size)
    return style, size, seeds


def generated_mazes(ref: str, flag: str = "maze") -> list:
    """The generated mazes a reference 'SIZE:SEEDS' or 'STYLE:SIZE:SEEDS' names."""
    from roughnav.maze.generate import make_maze

    style, size, seeds = parse_generated_ref(ref, flag)
    return [make_maze(size, seed, style) for seed in seeds]


def as_mazes(items: object) -> list:
    """Mazes from a mix of Maze objects and (size, seed) labmaze pairs."""
    from roughnav.maze.core import Maze
    from roughnav.maze.generate import generate_maze

    return [m if isinstance(m, Maze) else generate_maze(int(m[0]), int(m[1])) for m in items]
