"""``roughnav maze``: look at mazes, their rough maps and panoramas; export them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import typer

from roughnav.cli.parsing import parse_cell
from roughnav.errors import RoughnavError
from roughnav.maze import STYLES, Maze, make_maze, read_dmlab, write_dmlab
from roughnav.roughmap import NoiseKind, RoughMap, add_noise, check_proportion, parse_noise_kind

maze_app = typer.Typer(help="Mazes, rough maps and panoramas.", no_args_is_help=True)


def _style(style: str) -> str:
    if style not in STYLES:
        raise RoughnavError(f"--style {style!r}: use one of {', '.join(STYLES)}")
    return style


def load_maze(
    size: int | None, seed: int | None, file: Path | None, style: str = "labmaze"
) -> Maze:
    """A maze from SIZE SEED (of a style) or from a DeepMind Lab file."""
    if file is not None:
        if size is not None or seed is not None:
            raise RoughnavError("give either SIZE SEED or --file, not both")
        return read_dmlab(file)
    if size is None or seed is None:
        raise RoughnavError("give SIZE and SEED (for example: 13 0), or --file MAZE.txt")
    return make_maze(size, seed, _style(style))


def central_free_cell(maze: Maze) -> tuple[int, int]:
    """The free cell nearest the grid's centre."""
    centre = np.array([(maze.height - 1) / 2, (maze.width - 1) / 2])
    cells = maze.free_cells
    best = cells[np.argmin(((cells - centre) ** 2).sum(axis=1))]
    return int(best[0]), int(best[1])


def side_by_side(left: str, right: str, gap: str = "   ") -> str:
    """Two text blocks of equal line counts, side by side."""
    return "\n".join(
        a + gap + b for a, b in zip(left.splitlines(), right.splitlines(), strict=True)
    )


def show_maze(
    maze: Maze,
    cell: tuple[int, int] | None,
    noise: float,
    noise_kind: str,
    noise_seed: int,
    out: Path,
) -> tuple[str, Path]:
    """The text of a maze beside its rough map, and the PNG written to out."""
    from roughnav.report.maze_figures import maze_overview_figure
    from roughnav.sim import default_cache

    check_proportion(noise)
    kind = parse_noise_kind(noise_kind)
    cell = maze.require_free(cell, "--cell") if cell is not None else central_free_cell(maze)
    roughmap = RoughMap.from_maze(maze)
    if noise > 0:
        roughmap = add_noise(roughmap, noise, kind, seed=noise_seed)
    lines = maze.to_text().replace(" ", ".").replace("*", "#")
    text = side_by_side(lines, roughmap.to_text())
    panorama = default_cache().get(maze)[maze.cell_index[cell]]
    title = f"{maze.name}, panorama at {cell[0]},{cell[1]}"
    if noise > 0:
        title += f", map noise {kind} q={noise:g}"
    return text, maze_overview_figure(maze, roughmap, cell, panorama, out, title=title)


@maze_app.command("show")
def show(
    size: int | None = typer.Argument(None, help="Odd maze size 5..21 (border included)."),
    seed: int | None = typer.Argument(None, help="Generator seed."),
    file: Path | None = typer.Option(None, "--file", help="A DeepMind Lab maze file instead."),
    cell: str | None = typer.Option(None, "--cell", help="ROW,COL of the panorama's cell."),
    noise: float = typer.Option(0.0, "--noise", help="Map-noise proportion q in [0, 1]."),
    noise_kind: str = typer.Option(
        NoiseKind.FLIP.value,
        "--noise-kind",
        help="flip | mixed | wall-to-corridor | corridor-to-wall, or a plug-in (module:function).",
    ),
    noise_seed: int = typer.Option(0, "--noise-seed", help="Seed of the map noise."),
    out: Path | None = typer.Option(None, "--out", help="PNG path (default maze-SIZE-SEED.png)."),
    style: str = typer.Option("labmaze", "--style", help="labmaze | paper (corridor mazes)."),
) -> None:
    """Print a maze and its rough map as text, and write a PNG with the panorama at a cell."""
    maze = load_maze(size, seed, file, style)
    parsed = parse_cell(cell, "--cell") if cell is not None else None
    out = out or Path(f"{maze.name}.png")
    text, path = show_maze(maze, parsed, noise, noise_kind, noise_seed, out)
    typer.echo(f"{maze.name}: true maze (left) and rough map (right), '#' wall, '.' free")
    typer.echo(text)
    typer.echo(f"wrote {path}")


@maze_app.command("export")
def export(
    size: int = typer.Argument(..., help="Odd maze size 5..21."),
    seed: int = typer.Argument(..., help="Generator seed."),
    out: Path = typer.Option(..., "--out", help="Where to write the DeepMind Lab text file."),
    style: str = typer.Option("labmaze", "--style", help="labmaze | paper (corridor mazes)."),
) -> None:
    """Write a generated maze as a DeepMind Lab text file ('*' wall, ' ' free)."""
    path = write_dmlab(make_maze(size, seed, _style(style)), out)
    typer.echo(f"wrote {path}")


@maze_app.command("stats")
def stats(
    refs: list[str] = typer.Argument(
        ...,
        help="Maze references, each a set: SIZE:SEEDS (labmaze), paper:SIZE:SEEDS, or "
        "file:PATH (a DeepMind Lab file or a glob of them).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the rows as JSON instead."),
) -> None:
    """Print each set's shape statistics (the mean over its mazes) beside the paper's mazes of
    the same size, with the largest relative difference."""
    from roughnav.maze.stats import stats_rows
    from roughnav.pipeline.registry import resolve_maze_ref

    rows = stats_rows({ref: resolve_maze_ref(ref) for ref in refs})
    typer.echo(json.dumps(rows, indent=2) if as_json else stats_markdown(rows).rstrip())


def stats_markdown(rows: list[dict[str, Any]]) -> str:
    """``stats_rows`` as a Markdown table ('' where the paper's row has no such statistic)."""
    from roughnav.maze.stats import COLUMNS
    from roughnav.report.markdown import pipe_table

    def cell(row: dict[str, Any], key: str) -> str:
        value = row.get(key)
        return "" if value is None or value != value else COLUMNS[key][1].format(value)

    def gap(row: dict[str, Any]) -> str:
        worst = row.get("largest_difference")
        if not worst:
            return ""
        return f"{COLUMNS[worst['statistic']][0]} {worst['relative']:+.0%}"

    columns = ["mazes", "n", *(label for label, _ in COLUMNS.values()), "largest gap"]
    body = [
        [row["mazes"], row.get("count", ""), *(cell(row, k) for k in COLUMNS), gap(row)]
        for row in rows
    ]
    return pipe_table(columns, body)
