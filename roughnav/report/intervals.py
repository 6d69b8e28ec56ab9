"""95% bootstrap intervals for success rates (``scipy.stats.bootstrap``).

The unit resampled is the most independent one the data has: training seeds where there are at
least two (each seed's rate pools its mazes and tasks), otherwise mazes (each maze's rate pools
its tasks), otherwise single episodes. The basis is reported with every interval, so a reader
knows what the interval is over; a single training seed never pretends to a standard error.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 2_000


def bootstrap_mean(values: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """(mean, lo, hi): a 95% percentile-bootstrap interval of the mean of ``values``."""
    values = np.asarray(values, dtype=float)
    mean = float(values.mean())
    if len(values) < 2 or np.all(values == values[0]):
        return mean, mean, mean  # nothing varies: the interval is the point
    result = stats.bootstrap(
        (values,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return mean, float(result.confidence_interval.low), float(result.confidence_interval.high)


def success_intervals(results: pd.DataFrame, by: tuple[str, ...]) -> pd.DataFrame:
    """Per (by..., distance): mean success, 95% interval [lo, hi] and the resampled basis."""
    keys = [*by, "distance"]
    rows = []
    for group, frame in results.groupby(keys, sort=True):
        group = group if isinstance(group, tuple) else (group,)
        if frame.train_seed.nunique() >= 2:
            basis, units = "seeds", frame.groupby("train_seed")["success"].mean()
        elif frame.maze.nunique() >= 2:
            basis, units = "mazes", frame.groupby("maze")["success"].mean()
        else:
            basis, units = "tasks", frame["success"].astype(float)
        _, lo, hi = bootstrap_mean(units.to_numpy())
        cell = {"lo": lo, "hi": hi, "basis": basis, "resampled": len(units)}
        rows.append({**dict(zip(keys, group, strict=True)), **cell})
    return pd.DataFrame(rows, columns=[*keys, "lo", "hi", "basis", "resampled"])


def basis_phrase(table: pd.DataFrame) -> str:
    """What a table's intervals are over, for its caption: 'seeds (2 a cell: ...)', 'tasks'.

    With two seeds (or mazes) a percentile bootstrap's interval is their range, not a 95%
    interval in any useful sense; the caption says so rather than letting it pass as one.
    """
    if "basis" not in table or not table.basis.notna().any():
        return "-"
    parts = []
    for basis in sorted(table.basis.dropna().unique()):
        counts = table.resampled[table.basis == basis] if "resampled" in table else None
        if basis == "tasks" or counts is None or counts.isna().all():
            parts.append(basis)
            continue
        low, high = int(counts.min()), int(counts.max())
        many = f"{low}" if low == high else f"{low}-{high}"
        note = f"; with two, the interval is the two {basis}' range" if low == 2 else ""
        parts.append(f"{basis} ({many} a cell{note})")
    return ", ".join(parts)


def format_interval(mean: float, lo: float, hi: float, scale: float = 100.0) -> str:
    """'77.3 [72.1, 82.0]' in percent."""
    return f"{scale * mean:.1f} [{scale * lo:.1f}, {scale * hi:.1f}]"


def short_distance_summary(
    results: pd.DataFrame, max_distance: int = 3, by: tuple[str, ...] = ("method",)
) -> pd.DataFrame:
    """Per ``by`` (default: method): success over every episode at distances <= max_distance,
    with its 95% interval (the text's "success at distance <= 3" for unseen mazes, Section 5.2;
    Appendix E's average over distances <= 15)."""
    near = results[results.distance <= max_distance].assign(distance=0)
    if near.empty:
        return pd.DataFrame(columns=[*by, "mean", "lo", "hi", "basis"])
    means = near.groupby(list(by))["success"].mean().rename("mean").reset_index()
    intervals = success_intervals(near, by).drop(columns="distance")
    return means.merge(intervals, on=list(by))
