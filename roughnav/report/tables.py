"""A report's tables: success per series, maze size and distance with 95% intervals, per
noise realisation and per training seed, as Markdown and HTML, and the success figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.evaluation import success_by_distance
from roughnav.report.artefacts import panels_figure, wide_cells
from roughnav.report.html import table_html
from roughnav.report.intervals import (
    basis_phrase,
    format_interval,
    success_intervals,
)
from roughnav.report.markdown import pipe_table

SERIES = ("method", "noise", "noise_kind", "group")


def _label(row: pd.Series, varying: list[str]) -> str:
    parts = [str(row["method"])]
    if "noise" in varying or "noise_kind" in varying:
        parts.append(f"q={row['noise']:g} {row['noise_kind']}")
    if "group" in varying:
        parts.append(str(row["group"]))
    return ", ".join(parts)


def summary_keys(results: pd.DataFrame) -> tuple[str, ...]:
    """The columns a summary row is per (besides the distance): the series and maze size."""
    return tuple(c for c in SERIES if c in results.columns) + ("maze_size",)


def summarise(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame:
    """Success per (series, maze size, distance): mean, 95% interval, basis, episodes."""
    by = summary_keys(results)
    table = success_by_distance(results, missing if len(missing) else None, by=by)
    # 95% bootstrap intervals over seeds, else mazes, else tasks (roughnav.report.intervals).
    table = table.merge(success_intervals(results, by), on=[*by, "distance"], how="left")
    varying = [c for c in SERIES if c in table.columns and table[c].nunique() > 1]
    if "group" in varying and table.groupby("maze_size").group.nunique().max() == 1:
        varying.remove("group")  # one group a size: its panel (or heading) names it already
    table.insert(0, "series", [_label(r, varying) for _, r in table.iterrows()])
    return table


def realisations(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame | None:
    """Success per noise realisation (method, kind, proportion, noise seed, size, distance)
    where a noise setting was drawn more than once; None when every setting has one draw.

    The main table pools the draws; this shows how much the verdict depends on which one."""
    keys = ["noise_kind", "noise"]
    if results.empty or not {*keys, "noise_seed"} <= set(results.columns):
        return None
    draws = results.groupby(keys).noise_seed.nunique()
    several = draws[draws > 1].reset_index()[keys]
    if several.empty:
        return None
    rows = results.merge(several, on=keys)
    gone = None
    if len(missing) and {*keys, "noise_seed"} <= set(missing.columns):
        gone = missing.merge(several, on=keys)
    by = ("method", *keys, "noise_seed", "maze_size")
    table = success_by_distance(rows, gone, by=by)
    return table.merge(success_intervals(rows, by), on=[*by, "distance"], how="left")


def realisation_cells(table: pd.DataFrame) -> pd.DataFrame:
    """The per-realisation table: a row per (method, noise, seed, size), a cell per distance."""
    shown = table.assign(size=[f"{s}x{s}" for s in table.maze_size])
    return wide_cells(shown, ["method", "noise_kind", "noise", "noise_seed", "size"])


def per_seed(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame | None:
    """Success per training seed (series, seed, maze size, distance; 95% intervals over the
    evaluation mazes, else tasks) where the run has several seeds; None otherwise.

    The main table averages the seeds; this shows how far one seed's models agree with
    another's, which a mean over three seeds hides."""
    if results.empty or "train_seed" not in results or results.train_seed.nunique() < 2:
        return None
    by = (*[c for c in SERIES if c in results.columns], "train_seed", "maze_size")
    gone = missing if len(missing) and "train_seed" in missing.columns else None
    table = success_by_distance(results, gone, by=by)
    return table.merge(success_intervals(results, by), on=[*by, "distance"], how="left")


def seed_cells(table: pd.DataFrame) -> pd.DataFrame:
    """The per-seed table: a row per (method, the settings that vary, seed, size)."""
    varying = [c for c in SERIES if c != "method" and c in table and table[c].nunique() > 1]
    shown = table.assign(size=[f"{s}x{s}" for s in table.maze_size])
    return wide_cells(shown, ["method", *varying, "train_seed", "size"])


def seed_verdicts(
    results: pd.DataFrame, missing: pd.DataFrame, claims: list[str]
) -> dict[int, list[Any]]:
    """Each claim's verdict on each training seed's units alone (the relabel claim, which
    reads the training curves, is judged on the pooled run only)."""
    from roughnav.report.verdicts import verdicts

    judged = [c for c in claims if c != "relabel-50"]
    out = {}
    for seed in sorted(results.train_seed.unique()):
        gone = missing[missing.train_seed == seed] if len(missing) else missing
        out[int(seed)] = verdicts(summarise(results[results.train_seed == seed], gone), judged)
    return out


def success_figure(table: pd.DataFrame, title: str, path: Path) -> Path:
    """Success vs distance: a panel per maze size, a line and 95% band per series."""
    return panels_figure(table, "maze_size", "series", title, path, lambda s: f"{s}x{s}")


def markdown_table(table: pd.DataFrame) -> str:
    """Series x distance success (%), mean [95% interval], one block per maze size."""
    lines = []
    if "basis" in table.columns and table.basis.notna().any():
        lines += [f"Success (%) with 95% bootstrap intervals over {basis_phrase(table)}.", ""]
    empty = empty_distances(table)
    if empty:
        lines += [
            f"No task at d={', '.join(map(str, empty))}: no two free cells are that far apart "
            "in these mazes (the distances are left out; `missing.parquet` of each evaluation "
            "lists them).",
            "",
        ]
    distances = sorted(d for d in table.distance.unique() if d not in empty)
    for size in sorted(table.maze_size.unique()):
        lines += [f"### {size}x{size}", ""]
        panel = table[table.maze_size == size]
        body = []
        for name in dict.fromkeys(panel.series):
            rows = panel[panel.series == name].set_index("distance")
            cells = []
            for d in distances:
                if d not in rows.index or bool(rows.loc[d, "missing"]):
                    cells.append("-")
                else:
                    r = rows.loc[d]
                    cells.append(format_interval(r["mean"], r["lo"], r["hi"]))
            body.append([name, *cells])
        lines.append(pipe_table(["series", *(f"d={d}" for d in distances)], body))
    return "\n".join(lines)


def empty_distances(table: pd.DataFrame) -> list[int]:
    """The distances with no episode in any series or maze size."""
    if table.empty or "missing" not in table:
        return []
    flags = table.groupby("distance")["missing"].all()
    return [int(d) for d, gone in flags.items() if bool(gone)]


def _percent(frame: pd.DataFrame) -> pd.DataFrame:
    """Rates in [0, 1] as percent with one decimal (mean, lo, hi)."""
    return frame.assign(**{c: (100 * frame[c]).round(1) for c in ("mean", "lo", "hi")})


def html_table(table: pd.DataFrame) -> str:
    """Series x distance cells 'mean [lo, hi]' (%) per maze size, as HTML."""
    if table.empty:
        return "<p>No results.</p>"
    blocks = []
    table = table[~table.distance.isin(empty_distances(table))]
    for size in sorted(table.maze_size.unique()):
        wide = wide_cells(table[table.maze_size == size], ["series"])
        blocks.append(f"<h3>{size}x{size}</h3>" + table_html(wide))
    return "\n".join(blocks)


def html_larger(larger: pd.DataFrame) -> str:
    """The larger-mazes cells 'method's [lo, hi] / paper (difference)' as HTML, a row per
    method and size."""
    from roughnav.report.larger_mazes import cell_text

    wide = larger.assign(cell=[cell_text(r) for _, r in larger.iterrows()]).pivot_table(
        index=["method", "maze_size"], columns="distance", values="cell", aggfunc="first"
    )
    wide.columns = [f"d={d}" for d in wide.columns]
    return table_html(wide.reset_index())
