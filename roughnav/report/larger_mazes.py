"""Appendix A's table, reproduced beside the published one: rows 17 / 19 / 21, d = 1..35,
for each method of the study on its own (never pooled into one "ours").

Published values come from ``claims.yaml`` (``table_larger_mazes``). A summary row is the mean
of the table's cells (sizes x distances) inside its distance band. Recomputed that way, the
published cells give 77.2 and 43.7 for the first two bands, as printed, but 23.4 for
"20 < distance <= 35", where the paper prints 35.1: the report shows both.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from roughnav.claims import paper_claims
from roughnav.report.intervals import success_intervals

BANDS = {
    "distance <= 10": (0, 10),
    "10 < distance <= 20": (10, 20),
    "20 < distance <= 35": (20, 35),
}


def published_table() -> pd.DataFrame:
    """The paper's cells: size, distance, mean and stderr (percent)."""
    spec = paper_claims()["table_larger_mazes"]
    rows = []
    for size, cells in spec["rows"].items():
        for d, mean, err in zip(spec["distances"], cells["mean"], cells["stderr"], strict=True):
            rows.append({"maze_size": int(size), "distance": int(d), "mean": mean, "stderr": err})
    return pd.DataFrame(rows)


def reproduced_table(results: pd.DataFrame) -> pd.DataFrame:
    """Each method's cells from an evaluation's episodes: method, size, distance, mean, lo,
    hi (percent), basis. Methods are never pooled: each is its own row of the table."""
    spec = paper_claims()["table_larger_mazes"]
    sizes = [int(s) for s in spec["rows"]]
    frame = results[results.maze_size.isin(sizes) & results.distance.isin(spec["distances"])]
    by = ["method", "maze_size", "distance"]
    means = frame.groupby(by)["success"].mean().rename("mean")
    table = means.reset_index().merge(success_intervals(frame, ("method", "maze_size")), on=by)
    for column in ("mean", "lo", "hi"):
        table[column] = 100 * table[column]
    return table


def side_by_side(reproduced: pd.DataFrame) -> pd.DataFrame:
    """Each published cell with each method's beside it and the difference (method - paper,
    points): a row per method, size and distance."""
    published = published_table()
    frames = []
    for method in dict.fromkeys(reproduced.method):
        ours = reproduced[reproduced.method == method].drop(columns="method")
        merged = published.merge(
            ours, on=["maze_size", "distance"], how="left", suffixes=("_paper", "")
        )
        frames.append(merged.assign(method=method))
    if not frames:
        frames = [published.assign(method=None, mean_paper=published["mean"], mean=np.nan)]
    table = pd.concat(frames, ignore_index=True)
    table = table.rename(columns={"mean": "ours", "mean_paper": "paper", "stderr": "paper_se"})
    table["difference"] = table["ours"] - table["paper"]
    return table[["method", *[c for c in table.columns if c != "method"]]]


def _rows_of(table: pd.DataFrame, method: str | None) -> pd.DataFrame:
    """A method's rows (``None``: the placeholder rows of a study with no episodes in the
    table's sizes and distances, whose method is missing)."""
    return table[table.method.isna() if method is None else table.method == method]


def band_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per method and band: the published summary, the mean of the published cells and of
    the method's."""
    printed = paper_claims()["table_larger_mazes"]["summary"]
    rows = []
    for method in dict.fromkeys(table.method):
        cells_of = _rows_of(table, method)
        for band, (low, high) in BANDS.items():
            cells = cells_of[(cells_of.distance > low) & (cells_of.distance <= high)]
            ours = cells["ours"].dropna()
            rows.append(
                {
                    "method": method,
                    "band": band,
                    "paper_printed": float(printed[band]),
                    "paper_cells_mean": round(float(cells["paper"].mean()), 1),
                    "ours": float(ours.mean()) if len(ours) == len(cells) else np.nan,
                }
            )
    summary = pd.DataFrame(rows)
    summary["difference"] = summary["ours"] - summary["paper_cells_mean"]
    return summary


def cell_text(r: pd.Series) -> str:
    """'77.0 [71.0, 83.0] / 95.1 (-18.1)': ours [interval] / paper (difference)."""
    if np.isnan(r["ours"]):
        return f"missing / {r['paper']:.1f}"
    return (
        f"{r['ours']:.1f} [{r['lo']:.1f}, {r['hi']:.1f}] / {r['paper']:.1f} "
        f"({r['difference']:+.1f})"
    )


def markdown(table: pd.DataFrame, summary: pd.DataFrame) -> str:
    """Rows method x 17 / 19 / 21, d = 1..35: the method's cell [interval] / paper
    (difference); then the bands, a row per method and band."""
    from roughnav.report.markdown import pipe_table

    distances = sorted(table.distance.unique())
    cells = []
    for method in dict.fromkeys(table.method):
        for size in sorted(table.maze_size.unique()):
            of = _rows_of(table, method)
            rows = of[of.maze_size == size].set_index("distance")
            label = "no episodes" if method is None else method
            cells.append([label, size, *(cell_text(rows.loc[d]) for d in distances)])
    bands = [
        [
            "no episodes" if r.method is None else r.method,
            r.band,
            "missing" if np.isnan(r.ours) else f"{r.ours:.1f}",
            f"{r.paper_cells_mean:.1f}",
            f"{r.paper_printed:.1f}",
            "" if np.isnan(r.difference) else f"{r.difference:+.1f}",
        ]
        for r in summary.itertuples()
    ]
    band_columns = ["method", "band", "mean", "paper (cells)", "paper (printed)", "difference"]
    return (
        pipe_table(["method", "size", *(f"d={d}" for d in distances)], cells)
        + "\n"
        + pipe_table(band_columns, bands)
    )
