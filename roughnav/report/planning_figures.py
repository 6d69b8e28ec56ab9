"""Figures of the planner, like the paper's Appendix A: a rollout and a topological map."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D

from roughnav.maze import Maze
from roughnav.planning import EpisodeRecord, TopoMapExport
from roughnav.report.maze_figures import rough_map_codes
from roughnav.report.plotting import save_figure
from roughnav.roughmap import RoughMap

_MAP_COLOURS = ListedColormap(["#ffffff", "#444444", "#f2b98a", "#9fbfef"])


def _draw_map(ax: plt.Axes, maze: Maze, roughmap: RoughMap) -> None:
    ax.imshow(rough_map_codes(maze, roughmap), cmap=_MAP_COLOURS, vmin=0, vmax=3)
    ax.set_xticks(range(0, maze.width, 2))
    ax.set_yticks(range(0, maze.height, 2))


def _xy(cells: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(cells, dtype=float).reshape(-1, 2)
    return arr[:, 1], arr[:, 0]


def rollout_figure(
    maze: Maze,
    roughmap: RoughMap,
    record: EpisodeRecord,
    path: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """The rough map, start and goal, the initial plan, replans, failed landmarks, the path."""
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    _draw_map(ax, maze, roughmap)
    if record.initial_plan:
        x, y = _xy(record.initial_plan)
        ax.plot(x, y, "--", color="#1f77b4", lw=2.5, alpha=0.8)
    for plan in record.plans[1:]:
        x, y = _xy(plan)
        ax.plot(x, y, ":", color="#ff7f0e", lw=1.5, alpha=0.9)
    jitter = np.random.default_rng(0).uniform(-0.12, 0.12, size=(len(record.trajectory), 2))
    x, y = _xy(record.trajectory)
    ax.plot(x + jitter[:, 0], y + jitter[:, 1], "-", color="#2ca02c", lw=1.5)
    if record.failed_landmarks:
        x, y = _xy(record.failed_landmarks)
        ax.plot(x, y, "x", color="red", ms=11, mew=2.5)
    ax.plot(record.start[1], record.start[0], "o", color="#2ca02c", ms=12)
    ax.plot(record.goal[1], record.goal[0], "*", color="#d62728", ms=18)
    legend = [
        Line2D([], [], ls="--", color="#1f77b4", label="initial plan"),
        Line2D([], [], ls=":", color="#ff7f0e", label="replans"),
        Line2D([], [], color="#2ca02c", label="path travelled"),
        Line2D([], [], ls="", marker="x", color="red", label="failed landmark"),
        Line2D([], [], ls="", marker="o", color="#2ca02c", label="start"),
        Line2D([], [], ls="", marker="*", color="#d62728", label="goal"),
    ]
    ax.legend(handles=legend, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=3)
    outcome = "success" if record.success else f"failure ({record.outcome})"
    ax.set_title(
        title
        or f"{maze.name}: {outcome}, {record.steps} steps, {record.replans} replans, "
        f"{record.deleted_edges} edges deleted"
    )
    return save_figure(fig, path)


def topomap_figure(
    maze: Maze,
    roughmap: RoughMap,
    export: TopoMapExport,
    path: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """Blue for edges kept both ways, red arrows for one-way edges; deleted edges left out."""
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    _draw_map(ax, maze, roughmap)
    kept = set(export.edges)
    drawn = set()
    for a, b in sorted(kept):
        if (b, a) in kept:
            if (b, a) in drawn:
                continue
            ax.plot([a[1], b[1]], [a[0], b[0]], "-", color="#1f77b4", lw=2)
            drawn.add((a, b))
        else:
            ax.annotate(
                "",
                xy=(b[1], b[0]),
                xytext=(a[1], a[0]),
                arrowprops={"arrowstyle": "->", "color": "red", "lw": 2},
            )
    x, y = _xy(list(export.nodes))
    ax.plot(x, y, ".", color="#1f77b4", ms=5)
    legend = [
        Line2D([], [], color="#1f77b4", label="edge kept both ways"),
        Line2D([], [], color="red", marker=">", label="one-way edge"),
    ]
    ax.legend(handles=legend, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2)
    ax.set_title(title or f"{maze.name}: topological map, {len(export.deleted)} edges deleted")
    return save_figure(fig, path)
