"""Parsing CLI values into typed ones, with one-line errors that name the flag."""

from __future__ import annotations

import typer

from roughnav.errors import RoughnavError
from roughnav.maze import Cell
from roughnav.maze.specs import parse_int_list, parse_maze_spec, parse_seed_range

__all__ = [
    "device_option",
    "parse_cell",
    "parse_device",
    "parse_int_list",
    "parse_maze_spec",
    "parse_seed_range",
    "threads_option",
]


def parse_cell(text: str, flag: str) -> Cell:
    """'R,C' to (row, col)."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise RoughnavError(f"{flag} {text!r} is not ROW,COL (two integers)") from None


def device_option(evaluation: bool = False) -> typer.models.OptionInfo:
    """The ``--device`` (or ``--eval-device``) option of the commands that run networks."""
    if evaluation:
        return typer.Option(
            None,
            "--eval-device",
            help="Device of the evaluation units: auto | cpu | cuda | cuda:N (default: "
            "--device; cpu sends them to a cluster's CPU workers).",
        )
    return typer.Option(
        None,
        "--device",
        help="auto | cpu | cuda | cuda:N (default: ROUGHNAV_DEVICE, else auto: the first GPU "
        "torch sees, else the CPU).",
    )


def parse_device(value: str | None, flag: str = "--device") -> str | None:
    """A device flag's value checked (None stays None), or a one-line error naming the flag."""
    from roughnav.learned.device import check_device

    if value is None:
        return None
    try:
        return check_device(value)
    except RoughnavError as error:
        raise RoughnavError(f"{flag} {str(error).removeprefix('device ')}") from None


def threads_option() -> typer.models.OptionInfo:
    """The ``--threads`` option of the commands that run units."""
    return typer.Option(
        None,
        "--threads",
        min=1,
        help="torch threads per unit (default: the study's execution.threads, else the cores"
        " this process may use / workers); does not change results' keys.",
    )
