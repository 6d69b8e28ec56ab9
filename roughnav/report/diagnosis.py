"""The diagnosis as figures and Markdown: ``roughnav diagnose``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from roughnav.report.failures import Diagnosis
from roughnav.report.markdown import markdown_frame
from roughnav.report.plotting import plt, save_figure

COLUMNS = 4
"""Panels a row: a study's series (method x group x noise) wrap onto more rows."""


def _panels(count: int, title: str) -> tuple[plt.Figure, list[plt.Axes]]:
    """A grid of ``count`` panels, at most COLUMNS a row, the figure titled; spare axes hidden."""
    cols = min(count, COLUMNS)
    rows = -(-count // cols)
    fig, grid = plt.subplots(
        rows, cols, figsize=(3.6 * cols, 2.9 * rows + 0.8), squeeze=False, sharey=True
    )
    axes = list(grid.flat)
    for ax in axes[count:]:
        ax.set_visible(False)
    fig.suptitle(title)
    return fig, axes[:count]


def histogram_figure(diagnosis: Diagnosis, path: str | os.PathLike[str]) -> Path:
    """The per-edge success histogram, a panel per method."""
    methods = sorted(diagnosis.histogram.method.unique()) or ["(none)"]
    fig, axes = _panels(len(methods), "Per-edge success of truly traversable directed edges")
    for i, (ax, method) in enumerate(zip(axes, methods, strict=True)):
        part = diagnosis.histogram[diagnosis.histogram.method == method]
        ax.bar(part.bin, part.edges, color="tab:blue")
        ax.set_title(method, fontsize=9)
        ax.set_xlabel("pooled success rate")
        if i % COLUMNS == 0:
            ax.set_ylabel("directed edges")
        ax.tick_params(axis="x", labelrotation=30)
    fig.tight_layout()
    return save_figure(fig, path)


def outcome_figure(diagnosis: Diagnosis, path: str | os.PathLike[str]) -> Path:
    """How episodes end (goal / budget / no path) against distance, a panel per method."""
    frame = diagnosis.outcomes
    methods = sorted(frame.method.unique()) or ["(none)"]
    fig, axes = _panels(len(methods), "How episodes end")
    colours = {"goal": "tab:green", "budget": "tab:orange", "no-path": "tab:red"}
    colours["no-route"] = "tab:purple"  # tables written before no-route existed lack it
    shown: dict[str, object] = {}
    for i, (ax, method) in enumerate(zip(axes, methods, strict=True)):
        part = frame[frame.method == method].sort_values("distance")
        x = np.arange(len(part))
        bottom = np.zeros(len(part))
        for outcome, colour in colours.items():
            if outcome not in part:
                continue
            shown[outcome] = ax.bar(x, part[outcome], bottom=bottom, color=colour)
            bottom += part[outcome].to_numpy()
        ax.set_xticks(x, [str(d) for d in part.distance])
        ax.set_title(method, fontsize=9)
        ax.set_xlabel("distance (tiles)")
        if i % COLUMNS == 0:
            ax.set_ylabel("share of episodes")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    if shown:  # one legend for every panel, below them, so no bar is hidden under it
        fig.legend(list(shown.values()), list(shown), loc="lower center", ncol=len(shown))
    return save_figure(fig, path)


def _fmt(frame: pd.DataFrame) -> str:
    frame = frame.copy()
    for column in frame.columns:
        if frame[column].dtype.kind == "f":
            frame[column] = frame[column].map(lambda v: "-" if pd.isna(v) else f"{v:.3f}")
    return markdown_frame(frame).removesuffix("\n")


def diagnosis_markdown(diagnosis: Diagnosis, title: str) -> str:
    """The diagnosis's tables as Markdown."""
    parts = [
        f"# Diagnosis: {title}",
        "## How episodes end (share per distance)",
        _fmt(diagnosis.outcomes),
        "## Through a block (share per part of each block's tasks, in the order they ran)",
        "A block is one map's run of tasks (a maze, a training seed, a distance). A navigator "
        "that keeps its deletions across a block (`authors`) starts later tasks on a map that "
        "earlier ones cut: a no-route share that grows from part 1 to the last part is "
        "deletions kept across tasks. With a fresh map per task (`paper`, or "
        "`persist_deletions: false`) only the rough map leaves a task without a route, "
        "wherever the task falls in its block.",
        _fmt(diagnosis.blocks),
        "## Per-edge success with generated goals (truly traversable edges)",
        "patch: exact = the landmark's rough patch is the true one; wrong = map noise changed it.",
        _fmt(diagnosis.edges),
        "## Deletions",
        "A false deletion removed a truly traversable edge (the controller failed an edge that "
        "exists); a fake corridor cut removed an edge the rough map invented.",
        _fmt(diagnosis.deletions),
        "## Lost: attempts begun off the believed cell",
        "A failed way back to the previous landmark leaves the robot elsewhere than the map "
        "believes; its next attempt is charged to an edge it did not start from.",
        _fmt(diagnosis.belief),
        "## Directed edges by pooled success rate",
        _fmt(diagnosis.histogram),
    ]
    return "\n\n".join(parts) + "\n"


def write_diagnosis(diagnosis: Diagnosis, folder: str | os.PathLike[str], title: str) -> list[Path]:
    """diagnosis.md, the per-edge CSV and the two figures, written atomically into folder."""
    from roughnav.storage import atomic_write_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [
        atomic_write_text(folder / "diagnosis.md", diagnosis_markdown(diagnosis, title)),
        atomic_write_text(folder / "edges.csv", diagnosis.per_edge.to_csv(index=False)),
        histogram_figure(diagnosis, folder / "edge_success.png"),
        outcome_figure(diagnosis, folder / "outcomes.png"),
    ]
