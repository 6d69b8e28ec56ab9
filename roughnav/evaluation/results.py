"""The tidy results table (one row per episode) and its success-per-distance summary."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pandas as pd

from roughnav.errors import RoughnavError
from roughnav.storage import atomic_write_bytes

COLUMNS: tuple[str, ...] = (
    "method",
    "maze_size",
    "maze_seed",
    "maze",
    "train_seed",
    "noise_seed",
    "distance",
    "task",
    "success",
    "steps",
    "replans",
    "deleted_edges",
    "outcome",
)


def success_by_distance(
    results: pd.DataFrame,
    missing: pd.DataFrame | None = None,
    by: tuple[str, ...] = ("method", "maze_size"),
) -> pd.DataFrame:
    """Success rate per (by..., distance): mean and standard error over training seeds.

    Each training seed's rate pools its mazes and tasks; the standard error is over training
    seeds (0 with a single seed). Distances listed in ``missing`` (maze lacked them) and absent
    from results appear with NaN rates and ``missing=True``.
    """
    keys = [*by, "distance"]
    per_seed = (
        results.groupby([*keys, "train_seed"], as_index=False)["success"]
        .mean()
        .rename(columns={"success": "rate"})
    )
    grouped = per_seed.groupby(keys)["rate"]
    summary = grouped.agg(mean="mean", seeds="count").reset_index()
    sem = grouped.agg(lambda r: float(np.std(r, ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0)
    summary["stderr"] = sem.to_numpy()
    episodes = results.groupby(keys)["success"].count().to_numpy()
    summary["episodes"] = episodes
    summary["missing"] = False
    if missing is not None and len(missing):
        # Missing tables concatenated with empty ones come back with object columns; match the
        # summary's dtypes so the keys merge and the figure gets numbers.
        absent = missing[keys].drop_duplicates().astype({k: summary[k].dtype for k in keys})
        absent = absent.merge(summary[keys], on=keys, how="left", indicator=True)
        absent = absent[absent["_merge"] == "left_only"].drop(columns="_merge")
        if len(absent):
            absent = absent.assign(mean=np.nan, stderr=np.nan, seeds=0, episodes=0, missing=True)
            summary = pd.concat([summary, absent[summary.columns]], ignore_index=True)
    return summary.sort_values(keys).reset_index(drop=True)


def write_table(table: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write a table as .parquet or .csv (by suffix), atomically."""
    path = Path(path)
    buffer = io.BytesIO()
    if path.suffix == ".parquet":
        table.to_parquet(buffer, index=False)
    elif path.suffix == ".csv":
        table.to_csv(buffer, index=False)
    else:
        raise RoughnavError(f"results file {path}: use a .parquet or .csv suffix")
    return atomic_write_bytes(path, buffer.getvalue())


def read_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a table written by write_table."""
    path = Path(path)
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
