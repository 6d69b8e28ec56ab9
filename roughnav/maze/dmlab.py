"""Read and write DeepMind Lab text mazes: '*' is a wall, the entity tokens are free."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.maze.core import Maze
from roughnav.storage import atomic_write_text

WALL = "*"
#: Free tokens of DeepMind Lab's entity layer: empty, spawn (P), goal (G), apple (A), doors.
FREE_TOKENS = " .PGAIH"


def parse_dmlab(text: str, source: str = "<text>") -> Maze:
    """Parse DeepMind Lab maze text; errors name the source and the line."""
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    while lines and not lines[0].strip():
        lines.pop(0)
    if not lines:
        raise RoughnavError(f"maze file {source}: no maze rows found")
    width = len(lines[0])
    rows = []
    for lineno, line in enumerate(lines, start=1):
        if len(line) != width:
            raise RoughnavError(
                f"maze file {source} line {lineno}: ragged row of {len(line)} characters, "
                f"expected {width} like line 1"
            )
        for col, ch in enumerate(line, start=1):
            if ch != WALL and ch not in FREE_TOKENS:
                raise RoughnavError(
                    f"maze file {source} line {lineno} column {col}: unknown character {ch!r} "
                    f"(allowed: '*' wall, or free tokens {FREE_TOKENS!r})"
                )
        rows.append([ch == WALL for ch in line])
    walls = np.array(rows, dtype=bool)
    seed = int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)
    return Maze(walls=walls, name=Path(source).stem, texture_seed=seed)


#: The largest maze file read (a 101x101 maze is about 10 kB).
MAX_FILE_BYTES = 256 * 2**10
#: The most rows or columns a maze file may have.
MAX_SIDE = 101


def read_dmlab(path: str | os.PathLike[str]) -> Maze:
    """Read a DeepMind Lab maze file (at most ``MAX_FILE_BYTES``, ``MAX_SIDE`` a side)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise RoughnavError(
                f"maze file {path}: {size} bytes, more than a maze ({MAX_FILE_BYTES} at most)"
            )
        text = path.read_text()
    except OSError as exc:
        raise RoughnavError(f"maze file {path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise RoughnavError(f"maze file {path}: not text (a DeepMind Lab maze is text)") from None
    maze = parse_dmlab(text, source=str(path))
    if max(maze.shape) > MAX_SIDE:
        raise RoughnavError(
            f"maze file {path}: {maze.shape[0]}x{maze.shape[1]}, larger than {MAX_SIDE} a side"
        )
    return maze


def write_dmlab(maze: Maze, path: str | os.PathLike[str]) -> Path:
    """Write a maze as DeepMind Lab text, atomically."""
    return atomic_write_text(path, maze.to_text() + "\n")
