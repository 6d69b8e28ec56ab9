"""``roughnav demo``: what ``make demo`` runs."""

from __future__ import annotations

from pathlib import Path

import typer


def demo(
    out: Path = typer.Option(Path("demo"), "--out", help="Folder for the demo's outputs."),
) -> None:
    """Render a maze, its rough map (exact and noisy) and panoramas; print where they are."""
    from roughnav.cli.maze import show_maze
    from roughnav.maze import generate_maze, write_dmlab

    maze = generate_maze(13, 0)
    written = [write_dmlab(maze, out / f"{maze.name}.txt")]
    text, path = show_maze(maze, None, 0.0, "flip", 0, out / f"{maze.name}.png")
    written.append(path)
    _, noisy = show_maze(maze, (9, 2), 0.1, "flip", 0, out / f"{maze.name}-noise-0.1.png")
    written.append(noisy)
    typer.echo(text)
    for item in written:
        typer.echo(f"wrote {item}")
