"""Parsing CLI values into typed ones, with one-line errors that name the flag."""

from __future__ import annotations

from roughnav.errors import RoughnavError
from roughnav.maze import Cell


def parse_cell(text: str, flag: str) -> Cell:
    """'R,C' to (row, col)."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise RoughnavError(f"{flag} {text!r} is not ROW,COL (two integers)") from None


def parse_int_list(text: str, flag: str) -> tuple[int, ...]:
    """'1,5,10' to (1, 5, 10)."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise RoughnavError(f"{flag} {text!r} is not a comma-separated list of integers") from None
    if not values:
        raise RoughnavError(f"{flag} is empty: give comma-separated integers")
    return values


def parse_seed_range(text: str, flag: str) -> tuple[int, ...]:
    """'0-4' or '0,2,5' or '3' to seeds."""
    if "-" in text:
        lo, _, hi = text.partition("-")
        try:
            a, b = int(lo), int(hi)
        except ValueError:
            raise RoughnavError(f"{flag} seeds {text!r} are not LO-HI integers") from None
        if b < a:
            raise RoughnavError(f"{flag} seeds {text!r}: HI is below LO")
        return tuple(range(a, b + 1))
    return parse_int_list(text, flag)


def parse_maze_spec(text: str, flag: str = "--mazes") -> tuple[int, tuple[int, ...]]:
    """'SIZE:SEEDS' (seeds as LO-HI or a comma list) to (size, seeds)."""
    size, sep, seeds = text.partition(":")
    if not sep or not size or not seeds:
        raise RoughnavError(f"{flag} {text!r} is not SIZE:SEEDS (for example 15:0-4 or 13:0,3)")
    try:
        size_value = int(size)
    except ValueError:
        raise RoughnavError(f"{flag} {text!r}: size {size!r} is not an integer") from None
    return size_value, parse_seed_range(seeds, flag)
