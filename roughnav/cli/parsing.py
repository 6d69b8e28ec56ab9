"""Parsing CLI values into typed ones, with one-line errors that name the flag."""

from __future__ import annotations

from roughnav.errors import RoughnavError
from roughnav.maze import Cell
from roughnav.maze.specs import parse_int_list, parse_maze_spec, parse_seed_range

__all__ = ["parse_cell", "parse_int_list", "parse_maze_spec", "parse_seed_range"]


def parse_cell(text: str, flag: str) -> Cell:
    """'R,C' to (row, col)."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise RoughnavError(f"{flag} {text!r} is not ROW,COL (two integers)") from None
