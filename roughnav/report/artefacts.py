"""Each study's paper artefact in the paper's own layout, beside the published statement.

A study's claims say which artefacts it regenerates (``ARTEFACTS``): Figure 5 (a panel per
flip proportion), Appendix E (a panel per flipping scenario, a line per proportion, and the
average over distances <= 15), the continuous variant's distance-1 numbers, and Appendix A's
one maze against five. Figure 3 / 4 (a panel per maze size, every method) and the ablation's
three variants are the report's main figure; Appendix A's table is ``larger_mazes`` and its
figure, ours beside the published cells, is here.
Every artefact is drawn from the study's summary table (rates in [0, 1] with 95% bootstrap
intervals) or its episodes, both read back from MLflow.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from roughnav.report.intervals import format_interval, short_distance_summary
from roughnav.report.markdown import markdown_frame
from roughnav.report.plotting import plt, save_figure

SCENARIOS = ("wall-to-corridor", "corridor-to-wall", "mixed")


@dataclass(frozen=True)
class Artefact:
    """One regenerated paper artefact: a figure and/or a table, with what the paper says."""

    key: str
    title: str
    figure: Path | None
    table: pd.DataFrame | None
    paper: str


#: One marker a line, so that lines lying on each other (several methods at 100%) stay apart.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")


def panels_figure(
    table: pd.DataFrame,
    panel: str,
    line: str,
    title: str,
    path: Path,
    panel_title: Callable[[object], str] = str,
) -> Path:
    """Success vs distance: a panel per value of ``panel``, a line and 95% band per ``line``."""
    table = table.assign(missing=table.missing.astype(bool))
    panels = sorted(table[panel].unique()) if len(table) else ["no results"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    colours = plt.get_cmap("tab10")
    lines = list(dict.fromkeys(table[line])) if len(table) else []
    for ax, value in zip(axes[0], panels, strict=True):
        rows_of_panel = table[(table[panel] == value) & ~table.missing] if len(table) else table
        for i, name in enumerate(lines):
            rows = rows_of_panel[rows_of_panel[line] == name].sort_values("distance")
            if rows.empty:
                continue
            distance = rows.distance.to_numpy(dtype=float)
            colour = colours(i % 10)
            ax.plot(  # a marker of its own, smaller than the line before's: level lines show
                distance,
                100 * rows["mean"].to_numpy(float),
                marker=MARKERS[i % len(MARKERS)],
                markersize=max(3.5, 8.5 - 0.7 * i),
                color=colour,
                label=name,
            )
            ax.fill_between(  # the 95% bootstrap interval
                distance,
                100 * rows["lo"].to_numpy(float),
                100 * rows["hi"].to_numpy(float),
                color=colour,
                alpha=0.2,
            )
        ax.set_title(panel_title(value) if len(table) else "no results")
        ax.set_xlabel("start-goal distance (tiles)")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (%)")
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.tight_layout()
    fig.legend(  # below the panels, however many rows it takes
        handles,
        labels,
        loc="upper center",
        ncol=max(1, min(len(labels), 4)),
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(title, y=1.03)
    return save_figure(fig, path)


def wide_cells(table: pd.DataFrame, index: list[str]) -> pd.DataFrame:
    """Rows ``index``, a column per distance, cells 'mean [lo, hi]' in percent."""
    cells = table.assign(
        cell=[
            "missing" if bool(r.missing) else format_interval(r["mean"], r["lo"], r["hi"])
            for _, r in table.iterrows()
        ]
    )
    wide = cells.pivot_table(index=index, columns="distance", values="cell", aggfunc="first")
    wide.columns = [f"d={d}" for d in wide.columns]
    return wide.reset_index()


def _noise_rows(table: pd.DataFrame, kinds: tuple[str, ...]) -> pd.DataFrame:
    if "noise_kind" not in table or "noise" not in table:
        return table.iloc[:0]
    return table[table.noise_kind.isin(kinds) & (table.noise.astype(float) > 0)]


def _series(table: pd.DataFrame, base: str) -> pd.Series:
    """A line's label: ``base`` plus the maze size where several sizes share a panel."""
    if table.maze_size.nunique() > 1:
        return table[base].astype(str) + ", " + table.maze_size.astype(str) + "x"
    return table[base].astype(str)


def figure_5(
    table: pd.DataFrame, results: pd.DataFrame, out: Path, name: str, note: str = ""
) -> Artefact | None:
    """Figure 5: success vs distance, a panel per flip proportion, a line per method."""
    rows = _noise_rows(table, ("flip",))
    if rows.empty:
        return None
    rows = rows.assign(line=_series(rows, "method"), q=rows.noise.astype(float))
    figure = panels_figure(
        rows,
        "q",
        "line",
        "Figure 5: imprecise rough maps (flip)" + note,
        out / f"{name}-figure5.png",
        lambda q: f"{100 * float(q):g}% of cells sampled, flipped w.p. 0.5",
    )
    cells = wide_cells(rows.assign(flip=[f"{100 * q:g}%" for q in rows.q]), ["method", "flip"])
    return Artefact(
        "figure-5",
        "Figure 5: success per flip proportion" + note,
        figure,
        cells,
        "At 10% the paper's method keeps success >= 60% for distance <= 15; "
        "from 30% on it does not work well.",
    )


def appendix_e(
    table: pd.DataFrame, results: pd.DataFrame, out: Path, name: str, note: str = ""
) -> Artefact | None:
    """Appendix E: a panel per flipping scenario, a line per proportion; the mean over
    distances <= 15 per scenario and proportion with its 95% interval."""
    rows = _noise_rows(table, SCENARIOS)
    if rows.empty:
        return None
    rows = rows.sort_values(["method", "noise"])
    rows = rows.assign(line=[f"{r.method}, {100 * float(r.noise):g}%" for r in rows.itertuples()])
    order = {kind: i for i, kind in enumerate(SCENARIOS)}
    figure = panels_figure(
        rows.assign(panel=rows.noise_kind.map(order)),
        "panel",
        "line",
        "Appendix E: flipping scenarios" + note,
        out / f"{name}-appendix-e.png",
        lambda i: SCENARIOS[int(i)],
    )
    episodes = results[results.noise_kind.isin(SCENARIOS) & (results.noise > 0)]
    pooled = short_distance_summary(episodes, 15, ("method", "noise_kind", "noise"))
    summary = pd.DataFrame(
        {
            "method": pooled.method,
            "scenario": pooled.noise_kind,
            "proportion": [f"{100 * q:g}%" for q in pooled.noise],
            "success d<=15 (%)": [format_interval(r.mean, r.lo, r.hi) for r in pooled.itertuples()],
            "interval over": pooled.basis,
        }
    )
    return Artefact(
        "appendix-e",
        "Appendix E: the three flipping scenarios" + note,
        figure,
        summary,
        "At proportions <= 10%, the paper's average success over distance <= 15 is about 75%.",
    )


def continuous_d1(
    table: pd.DataFrame, results: pd.DataFrame, out: Path, name: str, note: str = ""
) -> Artefact | None:
    """Section 5.5's numbers: success at distance 1 per method with acceleration actions."""
    rows = table[(table.distance == 1) & ~table.missing.astype(bool)]
    if rows.empty:
        return None
    published = {"her": "about 40"}
    cells = pd.DataFrame(
        {
            "method": rows.method,
            "maze": [f"{s}x{s}" for s in rows.maze_size],
            "success d=1 (%)": [format_interval(r.mean, r.lo, r.hi) for r in rows.itertuples()],
            "paper (%)": [published.get(m, "-") for m in rows.method],
        }
    )
    return Artefact(
        "continuous-d1",
        "Continuous control: success at distance 1 (Section 5.5)" + note,
        None,
        cells,
        "HER reaches only about 40% at distance 1; ours is much better at short distances.",
    )


def one_against_five(
    table: pd.DataFrame,
    results: pd.DataFrame,
    out: Path,
    name: str,
    training: dict[str, int] | None = None,
    note: str = "",
) -> Artefact | None:
    """Appendix A: the controller trained on one maze against five, a panel per maze size,
    and the difference (five - one) per distance."""
    if "group" not in table or not training:
        return None
    rows = table[table.group.isin(training)]
    rows = rows.assign(mazes=[training[g] for g in rows.group])
    if rows.mazes.nunique() < 2:
        return None
    rows = rows.assign(line=[f"{r.method}, trained on {r.mazes}" for r in rows.itertuples()])
    figure = panels_figure(
        rows,
        "maze_size",
        "line",
        "Appendix A: multi-maze training (unseen mazes)" + note,
        out / f"{name}-multi-maze.png",
        lambda s: f"{s}x{s}",
    )
    present = rows[~rows.missing.astype(bool)]
    fewest, most = int(present.mazes.min()), int(present.mazes.max())
    means = present.pivot_table(
        index=["method", "maze_size", "distance"], columns="mazes", values="mean"
    )
    if fewest not in means or most not in means:
        return None
    diff = (100 * (means[most] - means[fewest])).round(1).rename("cell").reset_index()
    diff = diff.assign(trained=f"difference ({most} - {fewest}, points)")
    cells = wide_cells(
        rows.assign(trained=[f"{m} maze{'s' if m > 1 else ''}" for m in rows.mazes]),
        ["method", "maze_size", "trained"],
    )
    wide = diff.pivot_table(
        index=["method", "maze_size", "trained"], columns="distance", values="cell"
    )
    wide.columns = [f"d={d}" for d in wide.columns]
    both = pd.concat([cells, wide.reset_index()], ignore_index=True)
    both = both.sort_values(["method", "maze_size"], kind="stable")
    return Artefact(
        "multi-maze",
        f"Appendix A: {most} training mazes against {fewest}" + note,
        figure,
        both.rename(columns={"maze_size": "size"}),
        "Five mazes instead of one: about +20 points on 13x13; on 17x17 little change at "
        "short distance and about +30 at distance >= 30.",
    )


def larger_mazes_figure(
    table: pd.DataFrame, results: pd.DataFrame, out: Path, name: str, note: str = ""
) -> Artefact | None:
    """Appendix A drawn: a panel per size, ours (95% interval) and the published cells
    (band: +- 1.96 published standard errors); the table itself is ``larger_mazes``."""
    from roughnav.report.larger_mazes import published_table

    paper = published_table()
    ours = table[table.maze_size.isin(paper.maze_size) & (table.method == "our-oracle")]
    if ours.empty:
        return None
    published = paper.assign(
        line="paper (+- 1.96 s.e.)",
        lo=(paper["mean"] - 1.96 * paper["stderr"]) / 100,
        hi=(paper["mean"] + 1.96 * paper["stderr"]) / 100,
        mean=paper["mean"] / 100,
        missing=False,
    )
    drawn = pd.concat([ours.assign(line="our-oracle (95% interval)"), published], ignore_index=True)
    figure = panels_figure(
        drawn[["maze_size", "distance", "mean", "lo", "hi", "missing", "line"]],
        "maze_size",
        "line",
        "Appendix A: larger mazes, our-oracle beside the published cells" + note,
        out / f"{name}-appendix-a.png",
        lambda s: f"{s}x{s}",
    )
    return Artefact(
        "larger-mazes",
        "Appendix A drawn: our-oracle beside the published table" + note,
        figure,
        None,
        "Trained in one 15x15 maze: about 95% at distance 1 in every larger size, "
        "12-17% at distance 35 (the table below).",
    )


ARTEFACTS: dict[str, Callable[..., Artefact | None]] = {
    "imprecise-10": figure_5,
    "imprecise-scenarios": appendix_e,
    "continuous-her": continuous_d1,
    "multi-maze": one_against_five,
    "larger-mazes": larger_mazes_figure,
}


def paper_artefacts(
    table: pd.DataFrame,
    results: pd.DataFrame,
    claims: list[str],
    out: Path,
    name: str,
    training: dict[str, int] | None = None,
    note: str = "",
) -> list[Artefact]:
    """The artefacts the study's claims call for, in claim order (those with data); ``note``
    ends every figure's and table's title (the report's beyond-the-paper label)."""
    found = []
    for claim in claims:
        build = ARTEFACTS.get(claim)
        if build is None or table.empty:
            continue
        extra = {"training": training} if build is one_against_five else {}
        artefact = build(table, results, out, name, note=note, **extra)
        if artefact is not None:
            found.append(artefact)
    return found


def artefacts_markdown(found: list[Artefact]) -> str:
    """Each artefact's table under its title, with the paper's statement."""
    parts = []
    for a in found:
        parts.append(f"\n## {a.title}\n")
        if a.figure is not None:
            parts.append(f"![{a.title}]({a.figure.name})\n")
        if a.table is not None:
            parts.append(markdown_frame(a.table))
        parts.append(f"The paper: {a.paper}\n")
    return "\n".join(parts)
